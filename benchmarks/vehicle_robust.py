"""Policies for slow and delayed vehicles against the shipped one: landing on the point mass, the
attitude plant with a one-step delay, crazyflow's hb_x500 and its Crazyflie on the task scaled for it
(cf2x_L250, scaled 0.2: env/scaling.py; when the crazyflow extra is installed), sigma 0 and 2, with
the window (L = 50) and without, for every agent of each run, and each cell's mean step-to-step
change of the horizontal command (on the scaled task in the paper's units, as its sigma).

    python train.py --noise-from deck --disturbance-std 1 --ddpg.command-history 1 --ddpg.command-smoothing 0.1 \
        --num-seeds 3 --run-dir runs/robust3
    python benchmarks/vehicle_robust.py --policy pretrained/ddpg runs/robust3

A row per policy (a run's agents as policy:agent), vehicle, sigma and window: landing success,
lowest-highest over the paper's four trajectories, the worst trajectory's crash and timeout
shares, and the command change (m/s a step, over 50 episodes a trajectory). The same episodes fly
on every vehicle (docs/vehicles.md). `--beyond` flies vehicles outside the vehicle mix runs' training
instead (BEYOND). `--rangefinder SIGMA` gives every vehicle an accelerometer and a downward rangefinder
and every policy's filter both (export.py --rangefinder); the paper's sigma stays on the 12 readings. `--seed N`
flies other episodes (0 by default).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import uavland_jax  # noqa: F401  (switches SciPy's array API on before SciPy loads)
from uavland_jax.checks import nonnegative
from uavland_jax.control.hybrid import VERTICALS
from uavland_jax.control.kalman import with_rangefinder
from uavland_jax.control.tracker import tracker_controller
from uavland_jax.deploy.export import exported_policy
from uavland_jax.deploy.numpy_controller import SETTINGS_FILE, FormatError
from uavland_jax.env import EnvParams, vehicles
from uavland_jax.evaluation.metrics import alive_mask
from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_summary
from uavland_jax.evaluation.sensing import ACCELEROMETER
from uavland_jax.evaluation.vehicles import SCALED, VEHICLES, flying, vehicle_evaluator
from uavland_jax.training.checkpoint import CheckpointError
from uavland_jax.training.load import load_agents

sys.path.insert(0, str(Path(__file__).parent))
from env_throughput import machine  # noqa: E402

SIGMAS, WINDOWS, TRACED = (0.0, 2.0), (50, 0), 50  # TRACED episodes a trajectory give the command change
# --beyond: vehicles outside the vehicle mix runs' training (delays of 0-2 steps, the nominal attitude plant, the
# nominal X500): label -> EnvParams fields
BEYOND = {"attitude, 3-step delay": dict(plant="attitude", command_delay=3),
          "attitude, tilt twice as slow (0.3 s), 1-step delay": dict(plant="attitude", command_delay=1,
                                                                      attitude_tau=0.3),
          "attitude, tilt bound 20 degrees, 1-step delay": dict(plant="attitude", command_delay=1, tilt_max_deg=20.0),
          "hb_x500, +-20 % (mass, thrust, attitude rate, drag)": dict(plant="hb_x500", vehicle_spread=0.2)}


def policies(paths, rangefinder: bool = False, **strategy) -> dict:
    """{name: make(env)} for exported controllers and every agent of train.py runs, flown with the HybridStrategy
    fields `strategy` (none: each as it is), each filter with the accelerometer and the rangefinder if asked."""
    made = {}
    for path in paths:
        agents = [exported_policy(path)] if (path / SETTINGS_FILE).is_file() else load_agents(path)
        for i, agent in enumerate(agents):
            extra = dict(kalman=with_rangefinder(agent.hybrid.kalman)) if rangefinder else {}
            made[f"{path}:{i}" if len(agents) > 1 else str(path)] = agent.flown_with(**strategy, **extra) \
                if strategy or extra else agent.controller
    return made


def command_change(evaluator: Evaluator, name: str, condition: Condition) -> float:
    """Mean |c_t - c_(t-1)| of the horizontal command (m/s) over the live steps of TRACED episodes a trajectory."""
    e = evaluator.episodes
    indices = np.concatenate([np.arange(t * e, t * e + min(TRACED, e)) for t in range(len(evaluator.trajectories))])
    records = evaluator.run_episodes(name, condition, indices)
    command = records["action"][..., :2] * evaluator.env.params.uav_vxy_max  # the env's action, as m/s
    alive = np.asarray(alive_mask(records["done"])) > 0
    change = np.linalg.norm(np.diff(command[1:], axis=0), axis=-1)  # row 0 is the reset's (no action)
    return float(change[alive[2:]].mean())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", type=Path, nargs="+", default=[Path("pretrained/ddpg"), Path("runs/robust3")],
                        help="exported controllers or train.py runs (every agent)")
    parser.add_argument("--episodes", type=int, default=1000, help="per trajectory, on our own vehicles")
    parser.add_argument("--drone-episodes", type=int, default=200, help="per trajectory, on crazyflow's drones")
    parser.add_argument("--tracker", type=float, nargs="*", default=[], metavar="GAIN",
                        help="also the tracker alone (control/tracker.py) with each of these gains (1/s)")
    parser.add_argument("--tracker-limit", type=float, default=0.0, metavar="M/S",
                        help="the tracker's centring term's speed bound (0: unbounded)")
    parser.add_argument("--vertical", choices=VERTICALS, default=None,
                        help="fly every policy and the tracker with this vertical (default: each its own; the "
                             "tracker Table 2's)")
    parser.add_argument("--beyond", action="store_true",
                        help="instead, vehicles outside the vehicle mix runs' training (BEYOND: a 3-step delay, a "
                             "slower or weaker attitude plant, the X500 randomised)")
    parser.add_argument("--landing-smoothing", type=float, default=None, metavar="S",
                        help="fly every policy with this command low-pass in a landing (s; export.py's flag)")
    parser.add_argument("--ground-effect", action="store_true", help="crazyflow's drones with the ground effect")
    parser.add_argument("--rangefinder", type=float, default=None, metavar="M",
                        help="every vehicle with an accelerometer (evaluation/sensing.py's) and a rangefinder of this "
                             "sigma (m), every policy's filter fusing both; the tracker without them")
    parser.add_argument("--seed", type=int, default=0, help="the episodes' seed (the same episodes for every policy)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/vehicle_robust.json"))
    args = parser.parse_args()
    if args.episodes < 1 or args.drone_episodes < 1:
        parser.error("--episodes and --drone-episodes must be positive")
    if not 0 <= args.seed < 2**31:
        parser.error(f"--seed must be in [0, 2^31), got {args.seed}")
    if args.rangefinder is not None and not nonnegative(args.rangefinder):
        parser.error(f"--rangefinder must be finite and >= 0, got {args.rangefinder}")
    try:
        sensors = EnvParams() if args.rangefinder is None else EnvParams(**ACCELEROMETER, range_std=args.rangefinder)
        strategy = dict(vertical=args.vertical, landing_smoothing=args.landing_smoothing)
        controllers = policies(args.policy, args.rangefinder is not None,
                               **{k: v for k, v in strategy.items() if v is not None})
    except (FormatError, CheckpointError, ValueError) as error:
        parser.exit(1, f"error: {error}\n")
    if any(gain < 0 for gain in args.tracker) or args.tracker_limit < 0:
        parser.exit(2, "error: --tracker and --tracker-limit must be >= 0\n")
    vertical, limit = args.vertical or "rules", args.tracker_limit
    controllers.update({f"tracker {gain:g}/s": (lambda env, gain=gain: tracker_controller(env, gain=gain, limit=limit,
                                                                                         vertical=vertical))
                        for gain in args.tracker})
    chosen = ["point mass", "attitude, 1-step delay"] + (["hb_x500", *SCALED] if vehicles.available() else [])
    if args.beyond:
        chosen = [label for label, fields in BEYOND.items() if fields["plant"] not in vehicles.DRONES
                  or vehicles.available()]
    if not vehicles.available():
        print("note: crazyflow is not installed: its drones left out", file=sys.stderr)
    started, rows = time.perf_counter(), []
    print("| policy | vehicle | sigma | window | landing (%) | worst: crash / timeout (%) | command change (m/s) |")
    print("|---|---|---:|---|---:|---:|---:|")
    for label in chosen:
        fields = BEYOND[label] if args.beyond else VEHICLES[label]
        episodes = args.drone_episodes if fields["plant"] in vehicles.DRONES else args.episodes
        seed, ground_effect = args.seed, args.ground_effect
        if args.beyond:
            evaluator = Evaluator(controllers, episodes, seed, env_params=flying(fields, sensors, ground_effect))
        else:
            evaluator = vehicle_evaluator(label, controllers, sensors, episodes, seed, ground_effect=ground_effect)
        for name in evaluator.controllers:
            for sigma in SIGMAS:
                for window in WINDOWS:
                    condition = Condition("landing", sigma, window)
                    metrics, _ = evaluator.run(name, condition)
                    cells = {t: landing_summary(m) for t, m in evaluator.per_trajectory(metrics).items()}
                    success = [c["success_rate"] for c in cells.values()]
                    worst = min(cells.values(), key=lambda c: c["success_rate"])
                    change = command_change(evaluator, name, condition) / evaluator.scale
                    rows.append(dict(policy=name, vehicle=label, sigma=sigma, window=window, episodes=episodes,
                                     cells=cells, command_change=change))
                    print(f"| {name} | {label} | {sigma:g} | {'L = 50' if window else 'none'} | "
                          f"{min(success):.1f}-{max(success):.1f} | "
                          f"{worst['crash_rate']:.1f} / {worst['timeout_rate']:.1f} | {change:.3f} |", flush=True)
    seconds = time.perf_counter() - started
    print(f"{seconds:.0f} s on {machine()['cpu']}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    summary = dict(machine=machine(), seconds=seconds, ground_effect=args.ground_effect, vertical=args.vertical,
                   tracker_limit=args.tracker_limit, beyond=args.beyond, landing_smoothing=args.landing_smoothing,
                   rangefinder=args.rangefinder, seed=args.seed, rows=rows)
    args.out.write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
