"""The paper's result tables for a trained policy and the PID baseline, side by side with the
paper's published numbers:

    python eval.py --checkpoint runs/ddpg                # Tables 3, 4, 5, A2-A4, landing under noise
    python eval.py --checkpoint runs/ddpg --out results  # also results.json, CSVs and PNG figures
    python eval.py --controller pid                      # the PID baseline alone
    python eval.py --compare runs/ddpg runs/td3 ...      # Fig. 10 and Table 5 for every controller

Every condition (tracking or landing; sigma; intermittent window) runs all its episodes, of all
trajectories, in one vectorised, jitted rollout, and every controller sees the same episodes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

import uavland_jax
from uavland_jax.agents import brax_peers
from uavland_jax.agents.ddpg.saved import load_run, resolve
from uavland_jax.checkpoint import CheckpointError, load_meta, load_state
from uavland_jax.control import pid_controller, pid_kf_controller
from uavland_jax.env import EnvParams, UAVLanding
from uavland_jax.evaluation import plots
from uavland_jax.evaluation.compare import compare, comparison_table
from uavland_jax.evaluation.protocols import TRAJECTORIES, Condition, Evaluator, landing_summary, tracking_summary
from uavland_jax.evaluation.report import all_tables, write_results
from uavland_jax.parallel import make_mesh

DEFAULT_WINDOW = 50  # steps (2.5 s) of the intermittent window; the paper does not give its L
CLASSICAL = {"pid": pid_controller, "pid-kf": pid_kf_controller}  # Appendix A's PID; the same on the Kalman estimate


def policy_from_checkpoint(path: Path, agent: int, which: str):
    """(make_controller, env params, hidden width, run folder, meta) of one agent of a train.py checkpoint."""
    directory, step = resolve(path)
    step, meta = load_meta(directory, step)
    algo = meta.get("args", {}).get("algo", "ddpg")
    if algo in brax_peers.TRAINERS:  # Brax's policy: one agent, its final parameters
        try:
            env_params = EnvParams(**meta["env"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"the checkpoint in {directory} does not describe a run of this version: {error}") from None
        template = brax_peers.policy_template(algo, UAVLanding(env_params).observation_size)
        state = load_state(directory, step, jax.eval_shape(lambda: template))
        return (lambda env: brax_peers.brax_controller(algo, state, env)), env_params, algo, directory.parent, meta
    trainer, state, meta = load_run(path)
    seeds = meta["args"]["num_seeds"]
    if not 0 <= agent < seeds:
        raise ValueError(f"--agent must be in [0, {seeds}), got {agent}")
    params = state.best_actor_params if which == "best" else state.actor_params
    actor_params = jax.tree.map(lambda x: x[agent], params)
    return (lambda env: trainer.controller(actor_params, env)), trainer.env.params, trainer.config.hidden, directory.parent, meta


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, nargs="+",
                        help="train.py run folder(s) or checkpoint(s); more than one adds Table A5 (one row each)")
    parser.add_argument("--controller", choices=list(CLASSICAL), nargs="+", default=None,
                        help="classical controllers: alone, or beside --checkpoint (default there: pid)")
    parser.add_argument("--compare", type=Path, nargs="+",
                        help="train.py runs: Fig. 10 (line at 3 m/s) and Table 5 landing at sigma 0 and 2 for each "
                             "run, the PID and the filtered PID, in one table and bar chart")
    parser.add_argument("--agent", type=int, default=0, help="which of a --num-seeds run's agents to evaluate")
    parser.add_argument("--policy", choices=("best", "last"), default="best",
                        help="the checkpoint's best-evaluated actor or its last one")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per trajectory and condition")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 1.0, 2.0, 3.0, 4.0], help="noise sweep")
    parser.add_argument("--window-len", type=int, default=DEFAULT_WINDOW, help="intermittent window L (steps)")
    parser.add_argument("--trajectories", nargs="+", default=list(TRAJECTORIES))
    parser.add_argument("--out", type=Path, help="write results.json, one CSV per table and PNG figures here")
    parser.add_argument("--dump", type=Path, help="save every episode's per-step records here (npz, ~60 kB an episode)")
    parser.add_argument("--devices", type=int, default=None,
                        help="devices to split each condition's episodes over (default: all of jax.devices())")
    return parser.parse_args(argv)


def compare_runs(args) -> int:
    """Fig. 10 and Table 5's landing for every --compare run, the PID and the filtered PID."""
    controllers, seconds = {}, {}
    try:
        mesh = make_mesh(args.devices)
        for path in args.compare:
            make, _, _, folder, meta = policy_from_checkpoint(path, args.agent, args.policy)
            name = meta["args"].get("algo", "ddpg")
            name = name if name not in controllers else f"{name} ({path})"
            controllers[name], seconds[name] = make, training_seconds(folder)
    except (ValueError, CheckpointError) as error:
        return fail(str(error))
    controllers.update(CLASSICAL)
    start = time.perf_counter()
    results = compare(controllers, args.episodes, args.seed, mesh=mesh)
    results["training_seconds"] = seconds
    table = comparison_table(results, seconds)
    print(table.markdown() + "\n")
    if args.out is not None:
        write_results(args.out, results, [table], "comparison.json")
        plots.comparison_bars(results, args.out)
        print(f"wrote {args.out / 'comparison.json'}, {table.name}.csv and comparison.png")
    print(f"{time.perf_counter() - start:.1f} s on {mesh.size} {jax.default_backend()} device(s), compilation included")
    return 0


def training_seconds(run_dir: Path) -> float | None:
    """The run's training wall time, from the last record of its metrics.jsonl."""
    try:
        lines = (run_dir / "metrics.jsonl").read_text().splitlines()
        return float(json.loads(lines[-1])["wall_s"])
    except (OSError, IndexError, KeyError, ValueError):
        return None


def fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        return fail(f"--episodes must be positive, got {args.episodes}")
    for name, path in (("--out", args.out), ("--dump", args.dump)):
        if path is not None and path.exists() and not path.is_dir():
            return fail(f"{name} {path} is a file, not a folder")
    if args.compare:
        if args.checkpoint or args.controller:
            return fail("--compare takes the runs itself (and adds pid and pid-kf); drop --checkpoint/--controller")
        return compare_runs(args)
    sigmas = sorted(set(args.sigmas) | {0.0})
    try:
        EnvParams(trajectory=tuple(args.trajectories), noise_std=tuple(sigmas), window_len=args.window_len)
        controllers, widths, env_params, run_dir = {}, {}, EnvParams(), None
        if args.checkpoint:
            for i, path in enumerate(args.checkpoint):
                make, params, hidden, folder, _ = policy_from_checkpoint(path, args.agent, args.policy)
                if i == 0:
                    controllers["policy"], env_params, run_dir = make, params, folder
                widths[f"hidden {hidden}: {path}"] = make
        elif args.controller is None:
            return fail("give --checkpoint RUN (a train.py run), --controller pid or --compare RUN ...")
        for name in args.controller or ["pid"]:
            controllers[name] = CLASSICAL[name]
        mesh = make_mesh(args.devices)
    except (ValueError, CheckpointError) as error:
        return fail(str(error))

    start = time.perf_counter()
    results = evaluate(controllers, widths if len(widths) > 1 else {}, env_params, sigmas, args, mesh)
    tables = all_tables(results)
    print(f"{', '.join(controllers)}: {args.episodes} episodes per trajectory and condition, seed {args.seed}; "
          f"ours in this simulator, the paper's rows from MORSE\n")
    for table in tables:
        print(table.markdown() + "\n")
    if args.out is not None:
        write_results(args.out, results, tables)
        write_figures(controllers, env_params, args, results, run_dir)
        print(f"wrote {args.out / 'results.json'}, {len(tables)} CSVs and the figures")
    print(f"{time.perf_counter() - start:.1f} s on {mesh.size} {jax.default_backend()} device(s), compilation included")
    return 0


def evaluate(controllers: dict, widths: dict, env_params: EnvParams, sigmas, args, mesh=None) -> dict:
    """Every table's numbers, in the shape of results.json."""
    evaluator = Evaluator(dict(controllers, **{f"width/{k}": v for k, v in widths.items()}),
                          args.episodes, args.seed, args.trajectories, env_params, mesh)
    results = {
        "meta": dict(package_version=uavland_jax.__version__, episodes=args.episodes, seed=args.seed,
                     sigmas=sigmas, window_len=args.window_len, trajectories=list(args.trajectories),
                     landing_window_latest=evaluator.env.params.landing_window_latest,
                     checkpoints=[str(p) for p in args.checkpoint or []], agent=args.agent, policy=args.policy,
                     rates_in="percent", intervals="99.7 %: mean +- 3 standard errors; Wilson (z = 3) for rates"),
        "tracking": {}, "intermittent": {}, "landing": {}, "noise": {}, "landing_noise": {}, "landing_intermittent": {},
    }
    for name in controllers:
        for sigma in sigmas:
            key = str(float(sigma))
            tracking = run_split(evaluator, name, Condition("tracking", sigma), args)
            landing = run_split(evaluator, name, Condition("landing", sigma), args)
            windowed = run_split(evaluator, name, Condition("landing", sigma, args.window_len), args)
            for trajectory in args.trajectories:
                results["noise"].setdefault(name, {}).setdefault(trajectory, {})[key] = tracking_summary(tracking[trajectory])
                results["landing_noise"].setdefault(name, {}).setdefault(trajectory, {})[key] = landing_summary(landing[trajectory])
                results["landing_intermittent"].setdefault(name, {}).setdefault(trajectory, {})[key] = \
                    landing_summary(windowed[trajectory])
        results["tracking"][name] = {t: cells["0.0"] for t, cells in results["noise"][name].items()}
        results["landing"][name] = {t: cells["0.0"] for t, cells in results["landing_noise"][name].items()}
        tracking = run_split(evaluator, name, Condition("tracking", 0.0, args.window_len), args)
        results["intermittent"][name] = {t: tracking_summary(m) for t, m in tracking.items()}
    if widths:
        results["width"] = {}
        for label, make in widths.items():
            if make is controllers.get("policy"):  # the first checkpoint's sweep is already done
                results["width"][label] = results["noise"]["policy"]
                continue
            for sigma in sigmas:
                tracking = run_split(evaluator, f"width/{label}", Condition("tracking", sigma), args)
                for trajectory, m in tracking.items():
                    results["width"].setdefault(label, {}).setdefault(trajectory, {})[str(float(sigma))] = tracking_summary(m)
    return results


def run_split(evaluator: Evaluator, name: str, condition: Condition, args) -> dict:
    """One condition for one controller, split by trajectory; with --dump its records saved too."""
    metrics, records = evaluator.run(name, condition, dump=args.dump is not None)
    if records is not None:
        args.dump.mkdir(parents=True, exist_ok=True)
        stem = f"{name.replace('/', '_').replace(' ', '_').replace(':', '')}_{condition.mode}_sigma{condition.sigma:g}_L{condition.window_len}"
        path = args.dump / f"{stem}.npz"
        tmp = args.dump / f".{stem}.tmp.npz"
        np.savez_compressed(tmp, **records, trajectory_names=np.array(evaluator.trajectories))
        tmp.replace(path)
    return evaluator.per_trajectory(metrics)


def write_figures(controllers: dict, env_params: EnvParams, args, results: dict, run_dir: Path | None) -> None:
    """Fig. 7 and 9 from one sigma-0 episode per trajectory, Fig. 8, and the run's learning curve."""
    single = Evaluator(controllers, 1, args.seed, args.trajectories, env_params)
    tracking, landing = {}, {}
    for name in controllers:
        for mode, paths in (("tracking", tracking), ("landing", landing)):
            _, records = single.run(name, Condition(mode, 0.0), dump=True)
            done = records["done"]
            for i, trajectory in enumerate(args.trajectories):
                end = int(np.argmax(done[1:, i] > 0)) + 2 if done[1:, i].any() else len(done)
                uav, plat = records["uav_pos"][:end, i], records["plat_pos"][:end, i]
                paths.setdefault(name, {})[trajectory] = (uav, plat) if mode == "landing" else (uav[:, :2], plat[:, :2])
    plots.tracking_paths(tracking, args.out)
    plots.landing_paths(landing, args.out)
    plots.noise_curves(results, args.out)
    if run_dir is not None and (run_dir / "metrics.jsonl").is_file():
        plots.learning_curve(run_dir / "metrics.jsonl", args.out)


if __name__ == "__main__":
    sys.exit(main())
