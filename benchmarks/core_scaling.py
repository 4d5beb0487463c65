"""Speed-up over CPU cores: the env throughput and the training benchmarks pinned to one core
and run on all of them, with the parallel efficiency (speed-up / cores).

    python benchmarks/core_scaling.py            # env throughput, DDPG updates/s, time to 90 %
    python benchmarks/core_scaling.py --quick    # env throughput and updates/s only (a quick look)

Each measurement runs in a fresh process pinned with `taskset` to one core and to all of them;
XLA sizes its CPU thread pool from the cores the process may run on, so the pin is all it takes.
Linux only (taskset).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import machine  # noqa: E402

HERE = Path(__file__).resolve().parent


def run_pinned(cpus: list[int], script: str, *args: str) -> dict:
    """Runs benchmarks/`script` on the CPUs `cpus`; returns the JSON it wrote."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "result.json"
        pin = ",".join(map(str, cpus))
        command = ["taskset", "-c", pin, sys.executable, str(HERE / script), *args, "--out", str(out)]
        subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())


def measurements(quick: bool):
    """(name, higher_is_better, script args, extract(result) -> value)."""
    training = ("train_speed.py", "--quick") + (("--algos",) if quick else ())  # --algos alone: updates/s only
    rows = [
        ("env steps/s, 4096 envs", True,
         ("env_throughput.py", "--num-envs", "4096", "--steps", "200" if quick else "500"),
         lambda r: r["results"][0]["steps_per_s"]),
        ("DDPG updates/s, batch 256", True, training, lambda r: r["updates"]["updates_per_s"]),
    ]
    if not quick:
        rows.append(("time to 90 % landing, ours (s)", False, training,
                     lambda r: r["runs"]["ours"]["time_to_target_s"]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="env throughput and updates/s only")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/core_scaling.json"))
    args = parser.parse_args()
    if shutil.which("taskset") is None:
        parser.error("needs taskset (Linux util-linux)")
    cpus = sorted(os.sched_getaffinity(0))
    cores = len(cpus)
    if cores < 2:
        print("only one core is available to this process: nothing to scale over")
        return

    rows, cache = [], {}
    for name, higher_is_better, (script, *script_args), extract in measurements(args.quick):
        values = []
        for n in (1, cores):
            key = (n, script, *script_args)
            if key not in cache:  # train_speed.py --quick gives two of the rows
                cache[key] = run_pinned(cpus[:n], script, *script_args)
            values.append(extract(cache[key]))
        one, all_ = values
        speedup = None  # a run that did not reach its target has no time to compare
        if one is not None and all_ is not None:
            speedup = all_ / one if higher_is_better else one / all_
        rows.append(dict(measurement=name, one_core=one, all_cores=all_, cores=cores, speedup=speedup,
                         efficiency=None if speedup is None else speedup / cores))

    print(f"| measurement | 1 core | {cores} cores | speed-up | parallel efficiency |\n|---|---:|---:|---:|---:|")
    for r in rows:
        cells = [_fmt(r["one_core"]), _fmt(r["all_cores"]), _fmt(r["speedup"], "{:.2f}x"),
                 _fmt(r["efficiency"] and 100 * r["efficiency"], "{:.0f} %")]
        print(f"| {r['measurement']} | " + " | ".join(cells) + " |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(dict(machine=machine(), results=rows), indent=2))
    plot(rows, cores, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


def _fmt(value, spec: str = "{:.3g}") -> str:
    return "-" if value is None else spec.format(value)


def plot(rows, cores: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = [r["measurement"] for r in rows]
    ax.barh(names, [r["speedup"] or 0 for r in rows])
    ax.axvline(cores, color="grey", ls="--", lw=0.8, label=f"ideal ({cores}x)")
    ax.set(xlabel=f"speed-up, {cores} cores over 1", title="Scaling over CPU cores")
    ax.legend()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
