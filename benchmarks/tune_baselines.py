"""The baselines' tuning sweeps: each configuration trained by train.py (4 M env steps unless a row
says otherwise, train.py's default mix, seed 0), its best policy evaluated on Fig. 10 (line at
3 m/s, sigma 0) and Table 5's four trajectories at sigma 0, one table per algorithm (docs/tuning.md).

    python benchmarks/tune_baselines.py dqn-single            # its sweep: train (or reuse) and evaluate
    python benchmarks/tune_baselines.py dqn-single dqn-multi ddpg-3d --episodes 1000

A configuration's run folder (runs/tune/<algo>/<name>) is reused when complete, so an interrupted
sweep continues where it stopped. Every row sets every flag its sweep varies, so the table stays
reproducible when the registry's defaults change.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]
from uavland_jax.checkpoint import latest_step  # noqa: E402
from uavland_jax.env import PAPER_TRAJECTORIES  # noqa: E402
from uavland_jax.evaluation.compare import compare  # noqa: E402
from uavland_jax.evaluation.report import Table, _outcomes, write_atomically, write_results  # noqa: E402
from uavland_jax.runs import load_policy  # noqa: E402

# (name, train.py flags). The first row of each sweep is the configuration before tuning.
COARSE = ("-6", "-3", "-1", "0", "1", "3", "6")  # m/s per axis, absolute: the set before tuning
RELATIVE = ("-3", "-1", "-0.3", "0", "0.3", "1", "3")  # m/s per axis, offsets from the platform's estimated velocity


def dqn(lr="3e-4", tau="0.001", decay="1000000", bonus="1000", shaping="speed", relative=True, steps="4000000"):
    speeds = RELATIVE if relative else COARSE
    return ["--total-steps", steps, "--dqn.lr", lr, "--dqn.tau", tau, "--dqn.epsilon-decay-steps", decay,
            "--dqn.landing-bonus", bonus, "--dqn.descent-shaping", shaping,
            "--dqn.relative" if relative else "--dqn.no-relative", "--dqn.speeds", *speeds]


def ddpg3d(gamma="0.95", bonus="400", shaping="height", noise=("0", "1", "2", "3", "4"), steps="4000000",
           twin=False, crash="100", seed="0"):
    td3 = (["--ddpg.twin-critics", "--ddpg.policy-delay", "2", "--ddpg.target-noise", "0.2"] if twin
           else ["--ddpg.no-twin-critics", "--ddpg.policy-delay", "1", "--ddpg.target-noise", "0"])
    return ["--total-steps", steps, "--ddpg.gamma", gamma, "--ddpg.landing-bonus", bonus,
            "--ddpg.descent-shaping", shaping, "--noise-std", *noise, *td3, "--ddpg.crash-penalty", crash,
            "--seed", seed]


OLD = dict(lr="1e-3", tau="0.005", decay="4000000", bonus="400", shaping="height", relative=False)
DQN = [
    ("before", dqn(**OLD)),
    ("lr 3e-4, tau 0.001", dqn(**dict(OLD, lr="3e-4", tau="0.001"))),
    ("+ epsilon over 1 M steps", dqn(bonus="400", shaping="height", relative=False)),
    ("+ descent pay, bonus 1000", dqn(relative=False)),
    ("+ relative speeds", dqn()),
    ("+ 8 M env steps", dqn(steps="8000000")),
]
SWEEPS = {
    "dqn-single": DQN,
    "dqn-multi": DQN,
    "ddpg-3d": [
        ("before", ddpg3d()),
        ("gamma 0.98", ddpg3d(gamma="0.98")),
        ("bonus 1000", ddpg3d(bonus="1000")),
        ("descent pay, bonus 1000", ddpg3d(bonus="1000", shaping="speed")),
        ("+ sigma 0-2 training mix", ddpg3d(bonus="1000", shaping="speed", noise=("0", "1", "2"))),
        ("+ 8 M env steps", ddpg3d(bonus="1000", shaping="speed", steps="8000000")),
        ("glide pay, bonus 1000", ddpg3d(bonus="1000", shaping="glide")),
        ("descent pay, bonus 1000, TD3's critics", ddpg3d(bonus="1000", shaping="speed", twin=True)),
        ("gamma 0.98, TD3's critics", ddpg3d(gamma="0.98", twin=True)),
        ("glide pay, bonus 1000, TD3's critics", ddpg3d(bonus="1000", shaping="glide", twin=True)),
        ("descent pay, bonus 1000, crash 400, TD3's critics", ddpg3d(bonus="1000", shaping="speed", twin=True,
                                                                     crash="400")),
        ("descent pay, bonus 1000, TD3's critics, seed 1", ddpg3d(bonus="1000", shaping="speed", twin=True,
                                                                  seed="1")),
    ],
}


def train(algo: str, flags: list[str], run_dir: Path) -> Path:
    """Trains `algo` with train.py `flags` into `run_dir`, or continues it there (complete: nothing to do)."""
    command = [sys.executable, str(ROOT / "train.py"), "--algo", algo, "--run-dir", str(run_dir), *flags]
    if latest_step(run_dir / "checkpoints") is not None:  # continues an interrupted run, or finds it complete
        command.append("--resume")
    print("$", " ".join(command[1:]), flush=True)
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"error: training {run_dir} failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    return run_dir


def folder(name: str) -> str:
    return name.replace(" ", "_").replace(",", "").replace(":", "")


def row(algo: str, name: str, flags: list[str], run_dir: Path, episodes: int) -> dict:
    """The row's evaluation, kept in the run folder for the next pass (`episodes` must match)."""
    kept = run_dir / "tuning_row.json"
    earlier = json.loads(kept.read_text()) if kept.is_file() else {}
    if earlier.get("episodes") == episodes:
        # train() resumed the run with these flags, so they are the ones it was trained with.
        return dict(earlier, configuration=name, flags=" ".join(flags))
    saved = load_policy(run_dir)
    results = compare({algo: saved.controller}, episodes, seed=0, sigmas=(0.0,))
    best = saved.meta["best"][0]
    cells = {t: results["landing"][algo][t]["0.0"] for t in PAPER_TRAJECTORIES}
    result = dict(configuration=name, flags=" ".join(flags), fig10=results["fig10"][algo], table5_sigma0=cells,
                  best_env_steps=best["env_steps"], episodes=episodes)
    kept.write_text(json.dumps(result))
    return result


def table(algo: str, rows: list[dict], episodes: int) -> Table:
    header = ["configuration", "Fig. 10", *(f"{t} sigma 0" for t in PAPER_TRAJECTORIES), "best policy at (env steps)",
              "flags"]
    cells = [[r["configuration"], _outcomes(r["fig10"]),
              *(_outcomes(r["table5_sigma0"][t]) for t in PAPER_TRAJECTORIES), r["best_env_steps"], f"`{r['flags']}`"]
             for r in rows]
    return Table(algo, f"{algo}: landing success [99.7 % Wilson] / crash / timeout (%), {episodes} episodes a cell",
                 header, cells)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("algos", nargs="+", choices=list(SWEEPS))
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per evaluation cell")
    parser.add_argument("--runs", type=Path, default=Path("runs/tune"), help="where the sweep's runs go")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/tuning"), help="tables (md, csv, json)")
    args = parser.parse_args()
    for algo in args.algos:
        start, rows = time.perf_counter(), []
        for name, flags in SWEEPS[algo]:
            run_dir = train(algo, flags, args.runs / algo / folder(name))
            rows.append(row(algo, name, flags, run_dir, args.episodes))
            print(table(algo, rows[-1:], args.episodes).markdown().splitlines()[-1], flush=True)
        done = table(algo, rows, args.episodes)
        print("\n" + done.markdown() + f"\n\n{time.perf_counter() - start:.0f} s for the sweep\n")
        write_results(args.out, rows, [done], f"{algo}.json")  # the table's CSV and every row's numbers
        write_atomically(args.out / f"{algo}.md", done.markdown() + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
