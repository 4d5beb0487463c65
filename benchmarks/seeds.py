"""The default run as a distribution over seeds: `train.py --num-envs 256 --num-seeds 5` (five
agents in one vmapped jit, --algo the default's or another's; a complete run in --run-dir is reused,
an interrupted one resumed),
every agent's kept actor evaluated on the same episodes as eval.py's tables (1000 a cell) beside
the PID; each cell's median and worst seed, against the robust targets.

    python benchmarks/seeds.py                        # 5 seeds into runs/seeds-ddpg-vehicles, 1000 episodes a cell
    python benchmarks/seeds.py --num-seeds 3 --episodes 200 --run-dir runs/seeds3
    python benchmarks/seeds.py --algo ddpg --run-dir runs/seeds5   # the paper's hybrid on the point mass alone
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import machine  # noqa: E402
from tune_baselines import train  # noqa: E402

from uavland_jax.agents.registry import ALGOS, DEFAULT_ALGO  # noqa: E402
from uavland_jax.control import pid_controller, pid_kf_controller  # noqa: E402
from uavland_jax.evaluation.cells import cells, sigma_key  # noqa: E402
from uavland_jax.evaluation.seeds import over_seeds  # noqa: E402
from uavland_jax.evaluation.suite import EvalSpec, evaluate  # noqa: E402
from uavland_jax.evaluation.targets import (  # noqa: E402
    DEFAULT_WINDOW,
    LANDING_TARGETS,
    MEDIAN_WINDOW_TARGET,
    WINDOW_TARGETS,
)
from uavland_jax.evaluation.vehicles import paper_vehicle  # noqa: E402
from uavland_jax.files import write_atomically  # noqa: E402
from uavland_jax.training import CheckpointError, TrainArgs, load_policy  # noqa: E402
from uavland_jax.training.keep import RULES  # noqa: E402

SECTIONS = {"landing_noise": "success_rate", "landing_intermittent": "success_rate", "noise": "tsr"}
OUTCOMES = ("success_rate", "crash_rate", "timeout_rate")  # a landing cell's, shown for its median seed
PIDS = {"pid": pid_controller, "pid-kf": pid_kf_controller}  # evaluated beside the seeds


def seed_name(agent: int) -> str:
    return f"seed {agent}"


def spread(results: dict, num_seeds: int) -> dict:
    """section -> trajectory -> sigma -> the section's metric over the seeds (`seeds`, `median`,
    `worst`), the PIDs', and in a landing section the median seed's success, crash and timeout."""
    table = {}
    for section, metric in SECTIONS.items():
        for cell in cells(results, section):
            node = table.setdefault(section, {}).setdefault(cell.trajectory, {}).setdefault(cell.sigma, {})
            if cell.controller in PIDS:
                node[cell.controller] = cell.summary[metric]
            else:
                node.setdefault("summaries", []).append(cell.summary)
    for section, per_trajectory in table.items():
        for per_sigma in per_trajectory.values():
            for node in per_sigma.values():
                summaries = node.pop("summaries")
                assert len(summaries) == num_seeds
                seeds = over_seeds(summaries, SECTIONS[section])
                node.update(seeds=seeds["seeds"], median=seeds["median"], worst=seeds["worst"])
                if section != "noise":
                    node["median_seed"] = {k: seeds["median_seed"][k] for k in OUTCOMES}
    return table


def markdown(table: dict, section: str) -> str:
    """Landing: the median seed's success / crash / timeout [the worst seed's success]; tracking:
    median [worst] (the PID's, the filtered PID's)."""
    sigmas = sorted(next(iter(table[section].values())))
    rows = ["| trajectory | " + " | ".join(f"sigma {s:g}" for s in sigmas) + " |",
            "|---|" + "---:|" * len(sigmas)]
    for trajectory, per_sigma in table[section].items():
        nodes = [per_sigma[s] for s in sigmas]
        if section == "noise":
            values = [f"{n['median']:.1f} [{n['worst']:.1f}] ({n['pid']:.1f}, {n['pid-kf']:.1f})" for n in nodes]
        else:
            values = [" / ".join(f"{n['median_seed'][k]:.1f}" for k in OUTCOMES) + f" [{n['worst']:.1f}]"
                      for n in nodes]
        rows.append(f"| {trajectory} | " + " | ".join(values) + " |")
    return "\n".join(rows)


def missed_targets(table: dict) -> list[str]:
    """Every robust target the worst seed (or, where it says so, the median one) misses."""
    missed = []
    for section, targets, label in (("landing_noise", LANDING_TARGETS, "landing"),
                                    ("landing_intermittent", WINDOW_TARGETS, "landing with the window")):
        for trajectory, per_sigma in table[section].items():
            for sigma, target in targets.items():
                if sigma in per_sigma and per_sigma[sigma]["worst"] < target:
                    missed.append(f"{label}, {trajectory}, sigma {sigma:g}: worst seed {per_sigma[sigma]['worst']:.1f} "
                                  f"< {target:g}")
    sigma, target = MEDIAN_WINDOW_TARGET
    for trajectory, per_sigma in table["landing_intermittent"].items():
        if sigma in per_sigma and per_sigma[sigma]["median"] < target:
            missed.append(f"landing with the window, {trajectory}, sigma {sigma:g}: median seed "
                          f"{per_sigma[sigma]['median']:.1f} < {target:g}")
    for trajectory, per_sigma in table["noise"].items():
        for sigma, node in per_sigma.items():
            if node["worst"] < node["pid"]:
                missed.append(f"TSR, {trajectory}, sigma {sigma:g}: worst seed {node['worst']:.1f} "
                              f"< pid {node['pid']:.1f}")
    return missed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algo", choices=list(ALGOS), default=DEFAULT_ALGO, help="train.py --algo")
    parser.add_argument("--num-seeds", type=int, default=5, help="agents trained in one vmapped jit")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per cell")
    parser.add_argument("--run-dir", type=Path, help="the run (reused when complete; default: runs/seeds-ALGO)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/seeds.json"))
    parser.add_argument("--keep", choices=list(RULES), default=TrainArgs.keep, help="train.py --keep")
    args = parser.parse_args()
    if args.num_seeds < 1 or args.episodes < 1:
        parser.error("--num-seeds and --episodes must be positive")
    args.run_dir = args.run_dir or Path(f"runs/seeds-{args.algo}")
    start = time.perf_counter()
    train(args.algo, ["--num-envs", "256", "--num-seeds", str(args.num_seeds), "--keep", args.keep], args.run_dir)
    trained = time.perf_counter()
    try:
        runs = [load_policy(args.run_dir, agent=agent) for agent in range(args.num_seeds)]
    except (ValueError, CheckpointError) as error:  # e.g. a run in --run-dir with fewer agents
        raise SystemExit(f"error: {error}") from None
    controllers = {seed_name(agent): saved.controller for agent, saved in enumerate(runs)}
    env_params = paper_vehicle(runs[0].env_params)  # the paper's tables' vehicle, whatever the run trained on
    results = evaluate(dict(controllers, **PIDS), {}, env_params, EvalSpec(episodes=args.episodes))
    table = spread(results, args.num_seeds)
    missed = missed_targets(table)
    seconds = dict(train_s=trained - start, evaluate_s=time.perf_counter() - trained)
    print(f"{args.num_seeds} seeds of --algo {args.algo} ({args.run_dir}), {args.episodes} episodes a cell; "
          "median [worst seed] over the seeds\n")
    for title, section in (("Landing: success / crash / timeout (%) of the median seed [the worst seed's success]",
                             "landing_noise"),
                            (f"The same with the window L = {DEFAULT_WINDOW}", "landing_intermittent"),
                            ("Tracking TSR (%): median [worst seed] (the PID, the PID on the filter's estimate)",
                             "noise")):
        print(f"{title}\n\n{markdown(table, section)}\n")
    print("robust targets: every one met" if not missed else "robust targets missed:\n  " + "\n  ".join(missed))
    print(f"\ntraining {seconds['train_s']:.0f} s, evaluation {seconds['evaluate_s']:.0f} s")
    record = dict(machine=machine(), algo=args.algo, run_dir=str(args.run_dir), num_seeds=args.num_seeds,
                  episodes=args.episodes,
                  seconds=seconds, missed=missed, kept=[saved.meta["best"][agent] for agent, saved in enumerate(runs)],
                  spread={section: {t: {sigma_key(s): node for s, node in per_sigma.items()}
                                    for t, per_sigma in per.items()} for section, per in table.items()},
                  results=results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(args.out, json.dumps(record, indent=1, default=str).encode())
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
