"""Evaluate a controller on the paper's protocols and print its tables.

    python eval.py --controller pid --episodes 1000

Tracking (§4.2: altitude held at 5 m, RMSE x/y and TSR) and landing (§4.3: success rate) per
trajectory, every episode of a cell in one vectorised, jitted rollout.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import numpy as np

from uavland_jax import UAVLanding
from uavland_jax.control import pid_controller
from uavland_jax.evaluation.metrics import episode_metrics
from uavland_jax.rollout import rollout

TRAJECTORIES = ("linear", "circular", "random1", "random2")
CONTROLLERS = {"pid": pid_controller}


def evaluate(controller_name: str, trajectory: str, mode: str, episodes: int, seed: int, **env_kwargs) -> dict:
    env = UAVLanding(mode=mode, trajectory=trajectory, **env_kwargs)
    controller = CONTROLLERS[controller_name](env)
    run = jax.jit(lambda key: episode_metrics(rollout(env, controller, key, episodes, env.params.max_steps)))
    return {name: np.asarray(value) for name, value in run(jax.random.key(seed)).items()}


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=sorted(CONTROLLERS), default="pid", help="controller to evaluate")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per table cell")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise-std", type=float, default=0.0, help="sensor noise sigma (m, m/s)")
    parser.add_argument("--window-len", type=int, default=0, help="intermittent window length L (steps)")
    parser.add_argument("--trajectories", nargs="+", default=list(TRAJECTORIES))
    return parser.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        print(f"error: --episodes must be positive, got {args.episodes}", file=sys.stderr)
        return 2
    env_kwargs = dict(noise_std=args.noise_std, window_len=args.window_len)
    try:
        for trajectory in args.trajectories:
            UAVLanding(trajectory=trajectory, **env_kwargs)  # validates before any compilation
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    start = time.perf_counter()
    print(f"{args.controller}, sigma {args.noise_std:g}, window L = {args.window_len}, "
          f"{args.episodes} episodes a cell, seed {args.seed}\n")
    print("| trajectory | RMSE x (m) | RMSE y (m) | TSR (%) | landing success (%) |")
    print("|---|---:|---:|---:|---:|")
    for trajectory in args.trajectories:
        tracking = evaluate(args.controller, trajectory, "tracking", args.episodes, args.seed, **env_kwargs)
        landing = evaluate(args.controller, trajectory, "landing", args.episodes, args.seed, **env_kwargs)
        print(f"| {trajectory} | {tracking['rmse_x'].mean():.3f} | {tracking['rmse_y'].mean():.3f} "
              f"| {tracking['tsr'].mean():.1f} | {100 * landing['landed'].mean():.1f} |")
    print(f"\n{time.perf_counter() - start:.1f} s on {jax.default_backend()}, compilation included")
    return 0


if __name__ == "__main__":
    sys.exit(main())
