"""The paper's result tables for a trained policy and the PID baseline, side by side with the
paper's published numbers:

    python eval.py --checkpoint runs/ddpg                # Tables 3, 4, 5, A2-A4, landing under noise
    python eval.py --checkpoint runs/ddpg --out results  # also results.json, CSVs and PNG figures
    python eval.py --controller pid                      # the PID baseline alone
    python eval.py --compare runs/ddpg runs/td3 ...      # Fig. 10 and Table 5 for every controller
    python eval.py --policy-file pretrained/ddpg         # an exported controller (export.py), no checkpoint
    python eval.py --policy-file pretrained/ddpg --runtime numpy c   # ... and its NumPy and C code beside

Every condition (tracking or landing; sigma; intermittent window) runs all its episodes, of all
trajectories, in one vectorised, jitted rollout, and every controller sees the same episodes.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import sys
import time
from pathlib import Path
from typing import Annotated, Literal

import jax
import tyro

from uavland_jax.checks import nonnegative, require_memory, require_room
from uavland_jax.cli import fail, parse
from uavland_jax.control import pid_controller, pid_kf_controller
from uavland_jax.deploy.c_source import CompileError
from uavland_jax.deploy.export import RUNTIMES, exported_policy, host_controller
from uavland_jax.env import PAPER_TRAJECTORIES, EnvParams
from uavland_jax.env.trajectories import load_trajectory_module
from uavland_jax.evaluation import plots
from uavland_jax.evaluation.animation import animate_episode
from uavland_jax.evaluation.cells import POLICY
from uavland_jax.evaluation.compare import compare, comparison_table
from uavland_jax.evaluation.disturbances import disturbance_tables, evaluate_disturbances
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.evaluation.report import all_tables, write_results
from uavland_jax.evaluation.sensing import (
    accelerometer_controllers,
    evaluate_sensing,
    sensing_controllers,
    sensing_tables,
    with_the_sensors_read,
)
from uavland_jax.evaluation.suite import EvalSpec, evaluate, write_figures
from uavland_jax.evaluation.vehicles import evaluate_vehicles, paper_vehicle, require_vehicles, vehicle_tables
from uavland_jax.parallel import make_mesh
from uavland_jax.training.checkpoint import CheckpointError
from uavland_jax.training.load import load_agents, load_policy
from uavland_jax.training.settings import experiment

CLASSICAL = {"pid": pid_controller, "pid-kf": pid_kf_controller}  # Appendix A's PID; the same on the Kalman estimate


def classical(args: "EvalArgs") -> dict:
    """The classical controllers, flying --pid-row's gains on a trajectory outside Table A1."""
    return {name: functools.partial(make, other_row=args.pid_row) for name, make in CLASSICAL.items()}


@dataclasses.dataclass(frozen=True)
class EvalArgs:
    """The paper's result tables for trained policies and the PID baselines, beside the paper's numbers."""

    checkpoint: tuple[Path, ...] = ()
    """train.py run folder(s) or checkpoint(s); more than one adds Table A5 (one row each)"""
    controller: tuple[Literal["pid", "pid-kf"], ...] = ()
    """classical controllers: alone, or beside --checkpoint (default there: pid)"""
    compare: tuple[Path, ...] = ()
    """train.py runs, with pid and pid-kf: Fig. 10 (line at 3 m/s) and Table 5 at sigma 0 and 2, in one table, every
    agent of each run; runs that differ only in --seed are one row (median and worst seed)"""
    policy_file: tuple[Path, ...] = ()
    """exported controllers (export.py's folders), like --checkpoint: flown by the same JAX code"""
    runtime: tuple[Literal[RUNTIMES], ...] = ()
    """also fly the first --policy-file with its NumPy reference and/or its compiled C code (closed loop)"""
    trajectory_module: tuple[str, ...] = ()
    """Python files or modules that register trajectories, for --trajectories (a run's own are imported with it)"""
    pid_row: Literal[PAPER_TRAJECTORIES] = "linear"
    """Table A1's row of gains the PIDs fly on a trajectory outside Table A1 (it tunes one row per paper trajectory)"""
    agent: int = 0
    """which of a --num-seeds run's agents to evaluate (--compare: all of them)"""
    policy: Literal["best", "last"] = "best"
    """the checkpoint's best-evaluated policy or its last one"""
    animate: int = 0
    """also write a GIF of each of the first N landing episodes at --animate-sigma, the window on, on the first of
    --trajectories, every controller side by side (into --out)"""
    animate_sigma: float = 2.0
    """the sensor sigma of the animated episodes"""
    disturbances: bool = False
    """also landing under steady wind with gusts (0-6 m/s) and on the attitude plant with a command delay, sigma 0
    and 2, window on, for the first policy, pid and pid-kf, and both with an accelerometer (results.json's
    landing_wind and landing_plant)"""
    vehicles: bool = False
    """also landing on each vehicle (the point mass, the attitude plant with a 1-step delay, crazyflow's hb_x500
    and cf2x_L250: the crazyflow extra; the Crazyflie also on the task scaled for it, docs/vehicles.md), sigma 0 and
    2, window on and off, for the first policy, pid and pid-kf (results.json's vehicles and vehicles_no_window)"""
    ground_effect: bool = False
    """with --vehicles: crazyflow's drones with the ground effect (docs/vehicles.md)"""
    sensing: bool = False
    """also landing and tracking under the sensors per source (GPS, a downward camera, an accelerometer:
    docs/sensing.md), one setting changed at a time around GPS 1 m / 0.1 m/s and a 60-degree camera, sigma 0, for
    the first policy, pid and pid-kf, and both with the accelerometer (results.json's sensing and sensing_tracking)"""
    spec: Annotated[EvalSpec, tyro.conf.OmitArgPrefixes] = EvalSpec()
    out: Path | None = None
    """write results.json, one CSV per table and PNG figures here (a folder that holds results is refused
    without --replace)"""
    replace: bool = False
    """write over the results already in --out (and the episodes already in --dump)"""
    devices: int | None = None
    """devices to split each condition's episodes over (default: all of jax.devices())"""


def compare_runs(args: EvalArgs, runs: list[list], mesh) -> int:
    """Fig. 10 and Table 5's landing for every agent of every --compare run, the PID and the filtered
    PID; the runs of one experiment (the same settings but their seeds) are one row over their seeds."""
    experiments: dict[str, tuple[list, list]] = {}  # experiment -> (its runs' folders, their agents)
    for path, agents in zip(args.compare, runs):
        folders, seeds = experiments.setdefault(experiment(agents[0].meta), ([], []))
        seed = {k: agents[0].meta["args"][k] for k in ("seed", "num_seeds")}
        if any(seed == {k: a.meta["args"][k] for k in seed} for a in seeds):
            fail(f"--compare was given one seed of one experiment twice: {path} repeats {folders[0]}'s settings")
        folders.append(path)
        seeds += agents
    controllers, rows, seconds = {}, {}, {}
    for folders, agents in experiments.values():
        name = agents[0].algo if agents[0].algo not in rows else f"{agents[0].algo} ({folders[0]})"
        rows[name] = [name] if len(agents) == 1 else [f"{name} seed {i}" for i in range(len(agents))]
        controllers.update(zip(rows[name], (a.controller for a in agents)))
        times = [training_seconds(run_dir) for run_dir in dict.fromkeys(a.run_dir for a in agents)]  # a run once
        seconds[name] = None if None in times else sum(times)
    for name, controller in classical(args).items():
        controllers[name], rows[name] = controller, [name]
    start = time.perf_counter()
    results = compare(controllers, args.spec.episodes, args.spec.seed, mesh=mesh, rows=rows)
    results["training_seconds"] = seconds
    results["runs"] = {name: list(map(str, folders)) for name, (folders, _) in zip(rows, experiments.values())}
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


def tables(args: EvalArgs, runs: list, hosts: dict, mesh) -> int:
    """Every table for the first --checkpoint's (or --policy-file's) policy, Table A5 for all of them,
    the first's --runtime rows and the PIDs."""
    controllers, widths, env_params, run_dir = {}, {}, EnvParams(), None
    for i, (path, saved) in enumerate(zip(args.checkpoint + args.policy_file, runs)):
        if i == 0:
            controllers[POLICY], run_dir = saved.controller, saved.run_dir
            env_params = with_the_sensors_read(paper_vehicle(saved.env_params), saved)
        widths[f"hidden {saved.settings.get('hidden', saved.algo)}: {path}"] = saved.controller
    for runtime, host in hosts.items():
        controllers[f"{POLICY} ({runtime})"] = lambda env, host=host: host
    pids = classical(args)
    for name in args.controller or ("pid",):
        controllers[name] = pids[name]
    start = time.perf_counter()
    about = dict(checkpoints=[str(p) for p in args.checkpoint], policy_files=[str(p) for p in args.policy_file],
                 runtimes=list(args.runtime), agent=args.agent, policy=args.policy)
    results = evaluate(controllers, widths if len(widths) > 1 else {}, env_params, args.spec, mesh, about)
    result_tables = all_tables(results)
    first = runs[0] if runs else None
    if args.disturbances:
        imu = accelerometer_controllers(first)
        results.update(evaluate_disturbances(disturbance_controllers(args, controllers, runs) | imu, env_params,
                                             args.spec.episodes, args.spec.seed, args.spec.trajectories,
                                             args.spec.window_len))
        result_tables += disturbance_tables(results)
    if args.vehicles:
        results.update(evaluate_vehicles(disturbance_controllers(args, controllers, runs), env_params,
                                         args.spec.episodes, args.spec.seed, args.spec.trajectories,
                                         args.spec.window_len, args.ground_effect))
        result_tables += vehicle_tables(results)
    if args.sensing:
        chosen = {name: make for name, make in controllers.items() if name == POLICY}
        results.update(evaluate_sensing(sensing_controllers(chosen, classical(args), first),
                                        env_params, args.spec.episodes, args.spec.seed, args.spec.trajectories))
        result_tables += sensing_tables(results)
    print(f"{', '.join(controllers)}: {args.spec.episodes} episodes per trajectory and condition, "
          f"seed {args.spec.seed}; "
          f"ours in this simulator, the paper's rows from MORSE\n")
    for table in result_tables:
        print(table.markdown() + "\n")
    if args.out is not None:
        write_results(args.out, results, result_tables)
        write_figures(controllers, env_params, args.spec, results, args.out, run_dir)
        if args.disturbances:
            plots.disturbance_curves(results, args.out)
        if args.vehicles:
            plots.vehicle_curves(results, args.out)
        if args.sensing:
            plots.sensing_curves(results, args.out)
        print(f"wrote {args.out / 'results.json'}, {len(result_tables)} CSVs and the figures")
        if args.animate:
            write_animations(args, controllers, env_params)
    print(f"{time.perf_counter() - start:.1f} s on {mesh.size} {jax.default_backend()} device(s), compilation included")
    return 0


def disturbance_controllers(args: EvalArgs, controllers: dict, runs: list) -> dict:
    """The first policy (JAX), pid and pid-kf; and pid-kf with the policy's disturbance estimate
    where the policy's filter has one (so that its row says what the estimate does alone)."""
    pids = classical(args)
    chosen = {name: make for name, make in controllers.items() if name == POLICY}
    chosen.update({"pid": pids["pid"], "pid-kf": pids["pid-kf"]})
    kalman = runs[0].hybrid.kalman if runs and runs[0].hybrid is not None else None
    if kalman is not None and kalman.disturbance_std is not None:
        chosen["pid-kf, disturbance estimate"] = functools.partial(pids["pid-kf"], kalman=kalman)
    return chosen


def write_animations(args: EvalArgs, controllers: dict, env_params: EnvParams) -> None:
    """--animate: the first N landing episodes of the first trajectory at --animate-sigma with the window,
    the very episodes of the landing table's cell, one GIF each."""
    spec, trajectory = args.spec, args.spec.trajectories[0]
    evaluator = Evaluator(controllers, spec.episodes, spec.seed, spec.trajectories, env_params)
    condition = Condition("landing", args.animate_sigma, spec.window_len)
    records = {name: evaluator.run_episodes(name, condition, range(args.animate)) for name in controllers}
    for i in range(args.animate):
        path = args.out / f"landing_{trajectory}_sigma{args.animate_sigma:g}_L{spec.window_len}_episode{i}.gif"
        title = (f"landing on {trajectory}, sigma {args.animate_sigma:g}, window L = {spec.window_len} steps "
                 f"(episode {i} of the table's cell)")
        frames = animate_episode(records, i, title, path, env_params.dt)
        print(f"wrote {path} ({frames} frames)")


OUT_BYTES = 50e6  # results.json, the CSVs and the figures take a few MB
DUMP_BYTES_PER_EPISODE = 60e3  # compressed per-step records of one episode


def main(argv=None) -> int:
    args = parse(EvalArgs, argv, prog="eval.py")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        fail(f"--out {args.out} is a file, not a folder")
    written = (("--out", args.out, "results.json"), ("--dump", args.spec.dump, "*.npz"))
    held = [(flag, path) for flag, path, pattern in written
            if path is not None and path.is_dir() and any(path.glob(pattern))]
    if held and not args.replace:  # an earlier evaluation's results are not lost by a slip of the folder
        fail(f"{held[0][0]} {held[0][1]} already holds an evaluation's results; pass --replace to write over them "
             "or choose another folder")
    if args.compare and (args.checkpoint or args.controller or args.policy_file):
        fail("--compare takes the runs itself (and adds pid and pid-kf); drop --checkpoint/--policy-file/--controller")
    if args.compare and args.agent:
        fail("--compare evaluates every agent of each run; drop --agent")
    if not (args.compare or args.checkpoint or args.controller or args.policy_file):
        fail("give --checkpoint RUN (a train.py run), --policy-file DIR (an exported controller), --controller pid "
             "or --compare RUN ...")
    if args.animate and (args.out is None or args.compare):
        fail("--animate writes into --out, beside the tables of --checkpoint, --policy-file or --controller")
    if not nonnegative(args.animate_sigma):
        fail(f"--animate-sigma must be a finite sensor sigma >= 0, got {args.animate_sigma}")
    for flag, asked in (("--disturbances", args.disturbances), ("--vehicles", args.vehicles),
                        ("--sensing", args.sensing)):
        if asked and args.compare:
            fail(f"{flag} adds tables to --checkpoint, --policy-file or --controller, not to --compare")
    if args.ground_effect and not args.vehicles:
        fail("--ground-effect flies the drones of --vehicles: give --vehicles too")
    if args.runtime and not args.policy_file:
        fail("--runtime flies an exported controller: give --policy-file DIR (export.py writes one from a run)")
    try:
        for module in args.trajectory_module:
            load_trajectory_module(module)
        if args.compare:
            runs = [load_agents(path, which=args.policy) for path in args.compare]
        else:
            runs = [load_policy(path, args.agent, which=args.policy) for path in args.checkpoint]
        runs += [exported_policy(path) for path in args.policy_file]  # (a run's trajectory modules are now imported)
        args.spec.validate()
        if not 0 <= args.animate <= args.spec.episodes:  # after --episodes' own check
            fail(f"--animate must be in [0, --episodes = {args.spec.episodes}], got {args.animate}")
        if args.vehicles:
            require_vehicles()
        require_memory(args.spec.rollout_bytes(EnvParams().max_steps),
                       f"one condition's rollout (--episodes {args.spec.episodes} x {len(args.spec.trajectories)} "
                       "trajectories)")
        if args.out is not None:
            require_room(args.out, OUT_BYTES, "the results")
        if args.spec.dump is not None:
            controllers = (len(args.compare or args.checkpoint + args.policy_file) + len(args.runtime)
                           + len(args.controller or ("pid",)))
            conditions = 3 * len(args.spec.noise_sweep) + 1  # tracking, landing, landing with the window; Table 4
            require_room(args.spec.dump, DUMP_BYTES_PER_EPISODE * args.spec.episodes * len(args.spec.trajectories)
                         * conditions * controllers, "the dumped episodes")
        mesh = make_mesh(args.devices)
        hosts = {runtime: host_controller(args.policy_file[0], runtime) for runtime in dict.fromkeys(args.runtime)}
    except (ValueError, CheckpointError, CompileError) as error:
        fail(str(error))
    return compare_runs(args, runs, mesh) if args.compare else tables(args, runs, hosts, mesh)


if __name__ == "__main__":
    sys.exit(main())
