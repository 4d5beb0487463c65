"""The baselines' tuning sweeps: each configuration trained by train.py (4 M env steps unless a row
says otherwise, train.py's default mix, seed 0; a row with --num-seeds 3 trains three agents in one
run), the best policy of each of its agents evaluated on Fig. 10 (line at 3 m/s, sigma 0) and
Table 5's four trajectories at sigma 0, one table per algorithm (docs/tuning.md).

    python benchmarks/tune_baselines.py dqn-single            # its sweep: train (or reuse) and evaluate
    python benchmarks/tune_baselines.py dqn-single dqn-multi ddpg-3d --episodes 1000

A configuration's run folder (runs/tune/<algo>/<name>) is reused when complete, and its evaluation
(tuning_row.json there) when it had the same flags and episodes, so an interrupted sweep continues
where it stopped. Every row sets every flag its sweep varies, so the table stays
reproducible when the registry's defaults change.
"""

from __future__ import annotations

import argparse
import functools
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]
from uavland_jax.agents.registry import family_of  # noqa: E402
from uavland_jax.env import PAPER_TRAJECTORIES  # noqa: E402
from uavland_jax.evaluation.compare import compare  # noqa: E402
from uavland_jax.evaluation.report import Table, _outcomes, write_results  # noqa: E402
from uavland_jax.files import write_atomically  # noqa: E402
from uavland_jax.training.checkpoint import latest_step  # noqa: E402
from uavland_jax.training.load import load_policy  # noqa: E402

# (name, train.py flags). The first row of each sweep is the configuration before tuning.
COARSE = ("-6", "-3", "-1", "0", "1", "3", "6")  # m/s per axis, absolute: the set before tuning
RELATIVE = ("-3", "-1", "-0.3", "0", "0.3", "1", "3")  # m/s per axis, offsets from the platform's estimated velocity


def dqn(lr="3e-4", tau="0.001", decay="1000000", bonus="1000", shaping="speed", relative=True, steps="4000000",
        gamma="0.95", scale="1", crash="100", seeds="1"):
    speeds = RELATIVE if relative else COARSE
    return ["--total-steps", steps, "--dqn.lr", lr, "--dqn.tau", tau, "--dqn.epsilon-decay-steps", decay,
            "--dqn.landing-bonus", bonus, "--dqn.descent-shaping", shaping,
            "--dqn.relative" if relative else "--dqn.no-relative", "--dqn.speeds", *speeds, "--dqn.gamma", gamma,
            "--dqn.reward-scale", scale, "--dqn.crash-penalty", crash, "--num-seeds", seeds]


def ddpg3d(gamma="0.95", bonus="400", shaping="height", noise=("0", "1", "2", "3", "4"), steps="4000000",
           twin=False, crash="100", seed="0", scale="1", guide=False, seeds="1"):
    td3 = (["--ddpg.twin-critics", "--ddpg.policy-delay", "2", "--ddpg.target-noise", "0.2"] if twin
           else ["--ddpg.no-twin-critics", "--ddpg.policy-delay", "1", "--ddpg.target-noise", "0"])
    return ["--total-steps", steps, "--ddpg.gamma", gamma, "--ddpg.landing-bonus", bonus,
            "--ddpg.descent-shaping", shaping, "--noise-std", *noise, *td3, "--ddpg.crash-penalty", crash,
            "--ddpg.reward-scale", scale, "--ddpg.guide" if guide else "--ddpg.no-guide", "--seed", seed,
            "--num-seeds", seeds]


TD3_PAY = functools.partial(ddpg3d, bonus="1000", shaping="speed", twin=True)  # descent pay, bonus 1000, TD3's critics
KEPT = "tuning_row.json"  # a row's evaluation, in its run folder
OLD = dict(lr="1e-3", tau="0.005", decay="4000000", bonus="400", shaping="height", relative=False)
DQN = [
    ("before", dqn(**OLD)),
    ("lr 3e-4, tau 0.001", dqn(**dict(OLD, lr="3e-4", tau="0.001"))),
    ("+ epsilon over 1 M steps", dqn(bonus="400", shaping="height", relative=False)),
    ("+ descent pay, bonus 1000", dqn(relative=False)),
    ("+ relative speeds", dqn()),
    ("+ 8 M env steps", dqn(steps="8000000")),
]
SCALED_DQN = ("+ rewards x 0.01, 3 agents", dqn(steps="8000000", scale="0.01", seeds="3"))
SWEEPS = {
    "dqn-single": DQN + [
        ("+ 8 M env steps, 2 agents", dqn(steps="8000000", seeds="2")),
        SCALED_DQN,
        ("+ gamma 0.98, crash 1000, 3 agents", dqn(steps="8000000", scale="0.01", gamma="0.98", crash="1000",
                                                    seeds="3")),
        ("- gamma 0.98, 3 agents", dqn(steps="8000000", scale="0.01", crash="1000", seeds="3")),
    ],
    "dqn-multi": DQN + [SCALED_DQN],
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
        # Three agents a row from here (train.py --num-seeds 3): one seed's row said little.
        ("before, 3 agents (descent pay, bonus 1000, TD3's critics)", TD3_PAY(seeds="3")),
        ("+ gamma 0.98", TD3_PAY(gamma="0.98", seeds="3")),
        ("+ Table 2 guide", TD3_PAY(gamma="0.98", guide=True, seeds="3")),
        ("+ rewards x 0.01", TD3_PAY(gamma="0.98", guide=True, scale="0.01", seeds="3")),
        ("+ crash 1000", TD3_PAY(gamma="0.98", guide=True, scale="0.01", crash="1000", seeds="3")),
        # "-": "+ crash 1000" without one of its changes
        ("- rewards x 0.01", TD3_PAY(gamma="0.98", guide=True, crash="1000", seeds="3")),
        ("- Table 2 guide", TD3_PAY(gamma="0.98", scale="0.01", crash="1000", seeds="3")),
        ("- gamma 0.98: the default", TD3_PAY(guide=True, scale="0.01", crash="1000", seeds="3")),
    ],
}


def train(algo: str, flags: list[str], run_dir: Path) -> Path:
    """Trains `algo` with train.py `flags` into `run_dir`, or continues it there (complete: nothing to do)."""
    command = [sys.executable, str(ROOT / "train.py"), "--algo", algo, "--run-dir", str(run_dir), *flags]
    if latest_step(run_dir / "checkpoints") is not None:  # continues an interrupted run, or finds it complete
        if family_of(algo) == "brax":  # Brax's own loop saves its one checkpoint at the end, and cannot resume
            print(f"{run_dir} is complete (a Brax run)", flush=True)
            return run_dir
        command.append("--resume")
    print("$", " ".join(command[1:]), flush=True)
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"error: training {run_dir} failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    return run_dir


def folder(name: str) -> str:
    return name.replace(" ", "_").replace(",", "").replace(":", "")


def kept_row(run_dir: Path, name: str, flags: list[str], episodes: int) -> dict | None:
    """The row's evaluation kept by an earlier pass, if it had these flags and episodes."""
    kept = run_dir / KEPT
    earlier = json.loads(kept.read_text()) if kept.is_file() else {}
    if earlier.get("flags") == " ".join(flags) and earlier.get("episodes") == episodes:
        return dict(earlier, configuration=name)
    return None


def row(algo: str, name: str, flags: list[str], run_dir: Path, episodes: int) -> dict:
    """The row's evaluation, each of its agents (train.py --num-seeds), kept in the run folder."""
    seeds = int(flags[flags.index("--num-seeds") + 1]) if "--num-seeds" in flags else 1
    agents = []
    for agent in range(seeds):
        saved = load_policy(run_dir, agent=agent)
        results = compare({algo: saved.controller}, episodes, seed=0, sigmas=(0.0,))
        agents.append(dict(fig10=results["fig10"][algo], best_env_steps=saved.meta["best"][agent]["env_steps"],
                           table5_sigma0={t: results["landing"][algo][t]["0.0"] for t in PAPER_TRAJECTORIES}))
    result = dict(configuration=name, flags=" ".join(flags), agents=agents, episodes=episodes)
    write_atomically(run_dir / KEPT, json.dumps(result))
    return result


def table(algo: str, rows: list[dict], episodes: int) -> Table:
    header = ["configuration", "agent", "Fig. 10", *(f"{t} sigma 0" for t in PAPER_TRAJECTORIES),
              "best policy at (env steps)", "flags"]
    cells = [[r["configuration"], i, _outcomes(a["fig10"]),
              *(_outcomes(a["table5_sigma0"][t]) for t in PAPER_TRAJECTORIES), a["best_env_steps"],
              f"`{r['flags']}`" if i == 0 else ""]
             for r in rows for i, a in enumerate(r["agents"])]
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
            run_dir = args.runs / algo / folder(name)
            rows.append(kept_row(run_dir, name, flags, args.episodes)
                        or row(algo, name, flags, train(algo, flags, run_dir), args.episodes))
            print(table(algo, rows[-1:], args.episodes).markdown().splitlines()[-1], flush=True)
        done = table(algo, rows, args.episodes)
        print("\n" + done.markdown() + f"\n\n{time.perf_counter() - start:.0f} s for the sweep\n")
        write_results(args.out, rows, [done], f"{algo}.json")  # the table's CSV and every row's numbers
        write_atomically(args.out / f"{algo}.md", done.markdown() + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
