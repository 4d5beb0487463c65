"""Trains every row of the comparison with its registry defaults over --seeds seeds (runs/cmp,
reused when complete) and evaluates them all with the PIDs: `eval.py --compare`'s table, each
row's median and worst seed (docs/comparison.md).

    python benchmarks/comparison.py                       # every row, 3 seeds, 1000 episodes a cell
    python benchmarks/comparison.py --algos ddpg dqn-multi --seeds 1 --episodes 200

A row's seeds train in one vmapped run (`--num-seeds`, runs/cmp/<algo>); Brax's agents run
Brax's own loop, one seed a run (`--seed`, runs/cmp/<algo>-seed<i>), and eval.py joins runs that
differ only in their seed into one row.

Brax's raw-reading agents train at sigma 0 without windows (a memoryless policy gains nothing from
noisy episodes); every other row, the Brax agents on the filter's estimate included, trains on
train.py's default mix.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]
from tune_baselines import train  # noqa: E402

import eval as eval_script  # noqa: E402
from uavland_jax.agents.registry import family_of  # noqa: E402

RAW_MIX = ["--noise-std", "0", "--window-len", "0"]
DQN_STEPS = ["--total-steps", "8000000"]  # the DQNs were still improving at 4 M (docs/tuning.md)
ROWS = {  # algo -> train.py flags beyond its defaults
    "ddpg-vehicles": [], "ddpg": [], "ddpg-faithful": [], "ddpg-2d": [], "ddpg-3d": [], "td3": [],
    "dqn-single": DQN_STEPS, "dqn-multi": DQN_STEPS,
    "brax-sac": ["--total-steps", "600000", *RAW_MIX], "brax-ppo": ["--total-steps", "25000000", *RAW_MIX],
    "brax-sac-kf": ["--total-steps", "600000"], "brax-ppo-kf": ["--total-steps", "25000000"],
}


def row_runs(algo: str, seeds: int, root: Path) -> list[tuple[Path, list[str]]]:
    """(run folder, train.py flags) of each run that trains `algo`'s row over `seeds` seeds."""
    if family_of(algo) == "brax":
        return [(root / f"{algo}-seed{seed}", [*ROWS[algo], "--seed", str(seed)]) for seed in range(seeds)]
    return [(root / algo, [*ROWS[algo], "--num-seeds", str(seeds)])]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algos", nargs="+", choices=list(ROWS), default=list(ROWS))
    parser.add_argument("--seeds", type=int, default=3, help="seeds a row (agents of one run; Brax: runs)")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per cell")
    parser.add_argument("--runs", type=Path, default=Path("runs/cmp"), help="where the rows' runs go")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/compare"), help="eval.py --compare --out")
    parser.add_argument("--replace", action="store_true", help="write over the results already in --out")
    args = parser.parse_args()
    if args.seeds < 1 or args.episodes < 1:
        parser.error("--seeds and --episodes must be positive")
    if (args.out / "results.json").is_file() and not args.replace:  # found before the trainings, not after
        parser.error(f"--out {args.out} already holds an evaluation's results; pass --replace to write over them")
    runs = [train(algo, flags, run) for algo in args.algos for run, flags in row_runs(algo, args.seeds, args.runs)]
    return eval_script.main(["--compare", *map(str, runs), "--episodes", str(args.episodes), "--out", str(args.out)]
                            + ["--replace"] * args.replace)


if __name__ == "__main__":
    sys.exit(main())
