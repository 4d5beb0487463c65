"""Evaluate a controller on the paper's protocols and print its tables.

    python eval.py --controller pid --episodes 1000
    python eval.py --checkpoint runs/ddpg --noise-std 2

Tracking (§4.2: altitude held at 5 m, RMSE x/y and TSR) and landing (§4.3: success rate) per
trajectory, every episode of a cell in one vectorised, jitted rollout.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import numpy as np

from uavland_jax import UAVLanding
from uavland_jax.agents.ddpg.saved import load_run
from uavland_jax.checkpoint import CheckpointError
from uavland_jax.control import pid_controller
from uavland_jax.evaluation.metrics import episode_metrics
from uavland_jax.rollout import rollout

TRAJECTORIES = ("linear", "circular", "random1", "random2")
CONTROLLERS = {"pid": pid_controller}


def evaluate(make_controller, trajectory: str, mode: str, episodes: int, seed: int, **env_kwargs) -> dict:
    """Per-episode metrics of `make_controller(env)` on fresh episodes of one trajectory."""
    env = UAVLanding(mode=mode, trajectory=trajectory, **env_kwargs)
    controller = make_controller(env)
    run = jax.jit(lambda key: episode_metrics(rollout(env, controller, key, episodes, env.params.max_steps)))
    return {name: np.asarray(value) for name, value in run(jax.random.key(seed)).items()}


def hybrid_from_checkpoint(path: Path, agent: int, policy: str):
    """(name, controller factory) of agent `agent` of a train.py checkpoint: its best-evaluated
    actor ("best") or the one at the checkpoint's last step ("last")."""
    trainer, state, meta = load_run(path)
    seeds = meta["args"]["num_seeds"]
    if not 0 <= agent < seeds:
        raise ValueError(f"--agent must be in [0, {seeds}), got {agent}")
    params = state.best_actor_params if policy == "best" else state.actor_params
    actor_params = jax.tree.map(lambda x: x[agent], params)
    name = (f"hybrid DDPG ({trainer.config.filter} filter) from {path}, agent {agent}, "
            f"{policy} actor of {meta['env_steps']} env steps")
    return name, lambda env: trainer.controller(actor_params, env)


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=sorted(CONTROLLERS), default="pid", help="controller to evaluate")
    parser.add_argument("--checkpoint", type=Path, help="a train.py run folder or checkpoint: evaluate its hybrid policy")
    parser.add_argument("--agent", type=int, default=0, help="which of a --num-seeds run's agents to evaluate")
    parser.add_argument("--policy", choices=("best", "last"), default="best",
                        help="the checkpoint's best-evaluated actor or its last one")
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
        if args.checkpoint is None:
            name, make_controller = args.controller, CONTROLLERS[args.controller]
        else:
            name, make_controller = hybrid_from_checkpoint(args.checkpoint, args.agent, args.policy)
            env_kwargs["action_dims"] = 3  # the rules give vz outside the env
    except (ValueError, CheckpointError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2

    start = time.perf_counter()
    print(f"{name}, sigma {args.noise_std:g}, window L = {args.window_len}, "
          f"{args.episodes} episodes a cell, seed {args.seed}\n")
    print("| trajectory | RMSE x (m) | RMSE y (m) | TSR (%) | landing success (%) |")
    print("|---|---:|---:|---:|---:|")
    for trajectory in args.trajectories:
        tracking = evaluate(make_controller, trajectory, "tracking", args.episodes, args.seed, **env_kwargs)
        landing = evaluate(make_controller, trajectory, "landing", args.episodes, args.seed, **env_kwargs)
        print(f"| {trajectory} | {tracking['rmse_x'].mean():.3f} | {tracking['rmse_y'].mean():.3f} "
              f"| {tracking['tsr'].mean():.1f} | {100 * landing['landed'].mean():.1f} |")
    print(f"\n{time.perf_counter() - start:.1f} s on {jax.default_backend()}, compilation included")
    return 0


if __name__ == "__main__":
    sys.exit(main())
