"""Where the env step's time goes: the full step against versions with parts taken away.

    python benchmarks/compute_floor.py --num-envs 4096 --steps 1000

- full: the four-trajectory mix, noise sigma 2, 10 % dropout, window L = 50 (as throughput.py);
- no randomness: the same step with every counter-based draw replaced by the constant 0.5
  (the hash and the inverse-CDF Gaussians gone, everything else kept);
- linear only, no randomness: one trajectory branch instead of four;
- UAV dynamics only: the lag, acceleration bound and limits on (envs, 3) arrays, the arithmetic
  floor of a point-mass step.
Jitted `lax.scan` over `vmap`, random actions drawn before timing, best of 3, compilation apart.
"""

from __future__ import annotations

import argparse
import time
from unittest import mock

import jax
import jax.numpy as jnp

from uavland_jax import UAVLanding
from uavland_jax.env import random as env_random
from uavland_jax.env.dynamics import uav_step

FULL = dict(trajectory=("linear", "circular", "random1", "random2"), noise_std=2.0, dropout_prob=0.1, window_len=50)


def _rate(run, args, work, repeats=3):
    jax.block_until_ready(run(*args))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run(*args))
        best = min(best, time.perf_counter() - t0)
    return work / best


def env_rate(num_envs: int, steps: int, constant_draws: bool, **kwargs) -> float:
    env = UAVLanding(**kwargs)
    actions = jax.random.uniform(jax.random.key(1), (steps, num_envs, 2), minval=-1, maxval=1)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), num_envs))
    step = jax.vmap(env.step)

    def run(state, actions):
        state, rewards = jax.lax.scan(lambda s, a: (lambda s2: (s2, s2.reward.sum()))(step(s, a)), state, actions)
        return rewards.sum()

    if not constant_draws:
        return _rate(jax.jit(run), (state, actions), num_envs * steps)
    with mock.patch.object(env_random, "uniforms", lambda seed, counter, n: jnp.full(n, 0.5, jnp.float32)):
        return _rate(jax.jit(run), (state, actions), num_envs * steps)  # traced (and timed) with the patch


def dynamics_rate(num_envs: int, steps: int) -> float:
    params = UAVLanding().params
    commands = jax.random.uniform(jax.random.key(1), (steps, num_envs, 3), minval=-3, maxval=3)
    start = (jnp.zeros((num_envs, 3)).at[:, 2].set(5.0), jnp.zeros((num_envs, 3)))

    def run(start, commands):
        def body(c, command):
            pos, vel = jax.vmap(uav_step, in_axes=(0, 0, 0, None))(c[0], c[1], command, params)
            return (pos, vel), pos[:, 2].sum()
        return jax.lax.scan(body, start, commands)[1].sum()

    return _rate(jax.jit(run), (start, commands), num_envs * steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    if args.num_envs < 1 or args.steps < 1:
        parser.error("--num-envs and --steps must be positive")
    rows = [
        ("full step", env_rate(args.num_envs, args.steps, False, **FULL)),
        ("no randomness", env_rate(args.num_envs, args.steps, True, **FULL)),
        ("linear only, no randomness", env_rate(args.num_envs, args.steps, True, **dict(FULL, trajectory="linear"))),
        ("UAV dynamics only", dynamics_rate(args.num_envs, args.steps)),
    ]
    full = rows[0][1]
    print(f"{args.num_envs} envs, {args.steps} steps\n\n| step | env steps/s | vs full |\n|---|---:|---:|")
    for name, rate in rows:
        print(f"| {name} | {rate:.3g} | {rate / full:.1f}x |")


if __name__ == "__main__":
    main()
