"""Does a crazyflow drone's landing need crazyflow's 500 Hz dynamics? The same landing episodes
flown at each dynamics rate, their results and speed side by side.

    python benchmarks/vehicle_rates.py                       # pretrained/ddpg on hb_x500
    python benchmarks/vehicle_rates.py --plant cf2x_L250 --controller pid-kf

Landing with the window (L = 50) at sigma 0 and 2 on the four trajectories, the same seeded
episodes at every rate (EnvParams.dynamics_hz; the controller stays at 100 Hz). Prints each cell's
landings and crashes per rate, the largest difference from 500 Hz in points, and the env's steps
per second at each rate (env_throughput.py's measure: its env, 4096 envs, best of 3).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import measure  # noqa: E402

from uavland_jax.control import pid_kf_controller  # noqa: E402
from uavland_jax.deploy.export import exported_policy  # noqa: E402
from uavland_jax.deploy.numpy_controller import FormatError  # noqa: E402
from uavland_jax.env import vehicles  # noqa: E402
from uavland_jax.evaluation.protocols import Condition, Evaluator  # noqa: E402
from uavland_jax.evaluation.suite import DEFAULT_WINDOW  # noqa: E402

SIGMAS = (0.0, 2.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy-file", type=Path, default=Path("pretrained/ddpg"))
    parser.add_argument("--controller", default="policy", choices=["policy", "pid-kf"])
    parser.add_argument("--plant", default="hb_x500", choices=vehicles.DRONES)
    parser.add_argument("--rates", type=int, nargs="+", default=[500, 200, 100])
    parser.add_argument("--episodes", type=int, default=1000, help="per trajectory and condition")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error("--episodes must be positive")
    try:
        saved = exported_policy(args.policy_file)
        make = saved.controller if args.controller == "policy" else pid_kf_controller
        base = saved.env_params.replace(plant=args.plant)
        evaluators = {rate: Evaluator({args.controller: make}, args.episodes, 0,
                                      env_params=base.replace(dynamics_hz=rate)) for rate in args.rates}
    except (FormatError, ValueError) as error:
        parser.exit(1, f"error: {error}\n")
    cells = {}
    for rate, evaluator in evaluators.items():
        for sigma in SIGMAS:
            metrics, _ = evaluator.run(args.controller, Condition("landing", sigma, DEFAULT_WINDOW))
            for trajectory, m in evaluator.per_trajectory(metrics).items():
                cells.setdefault((trajectory, sigma), {})[rate] = (100 * float(np.mean(m["landed"] > 0)),
                                                                   100 * float(np.mean(m["crashed"] > 0)))
    reference = args.rates[0]
    print(f"{args.controller} on {args.plant}, landing with the window (L = {DEFAULT_WINDOW}), {args.episodes} "
          f"episodes a cell: landed / crashed (%) per dynamics rate\n")
    print("| trajectory | sigma | " + " | ".join(f"{r} Hz" for r in args.rates) + " |\n|---|---:|"
          + "---:|" * len(args.rates))
    for (trajectory, sigma), by_rate in cells.items():
        print(f"| {trajectory} | {sigma:g} | " + " | ".join(f"{by_rate[r][0]:.1f} / {by_rate[r][1]:.1f}"
                                                        for r in args.rates) + " |")
    for rate in args.rates[1:]:
        gap = max(abs(c[rate][0] - c[reference][0]) for c in cells.values())
        print(f"\n{rate} Hz: largest landing difference from {reference} Hz {gap:.1f} points")
    for rate in args.rates:
        speed = measure(4096, 50, plant=args.plant, dynamics_hz=rate)["steps_per_s"]
        print(f"{rate} Hz: {speed:.3g} env steps/s (4096 envs, env_throughput.py's env)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
