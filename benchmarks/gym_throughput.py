"""Env steps per second through the Gymnasium API (uavland_jax.gym) against the raw jitted env.

    python benchmarks/gym_throughput.py            # 256 and 4096 envs, 500 steps
    python benchmarks/gym_throughput.py --quick    # 200 steps (a quick look)

The benchmarks' env (the four-trajectory mix, sigma 2, 10 % dropout, window 50, random actions
drawn beforehand). Gymnasium: `gymnasium.make_vec("UAVLanding-v0", num_envs=N)` stepped in a
Python loop, every step's observations, rewards, flags and info copied to NumPy (what a
Gymnasium learner receives); and the single env (`gymnasium.make`), one step a call. Raw: jitted
`vmap(env.step)` under `lax.scan` (benchmarks/env_throughput.py). Best of 3, compilation apart.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import BENCH_ENV, best_time, machine, measure  # noqa: E402

from uavland_jax.files import write_atomically  # noqa: E402
from uavland_jax.gym import ENV_ID  # noqa: E402


def gym_vector(num_envs: int, steps: int) -> float:
    envs = gymnasium.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **BENCH_ENV)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, num_envs, 2)).astype(np.float32)
    envs.reset(seed=0)

    def run():
        for a in actions:
            envs.step(a)

    best, _ = best_time(run, 3)
    return num_envs * steps / best


def gym_single(steps: int) -> float:
    env = gymnasium.make(ENV_ID, **BENCH_ENV)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2)).astype(np.float32)
    env.reset(seed=0)

    def run():
        for a in actions:
            if env.step(a)[2:4] != (False, False):
                env.reset()

    best, _ = best_time(run, 3)
    return steps / best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/gym_throughput.json"))
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be positive")
    steps = 200 if args.quick else args.steps
    start = time.perf_counter()
    rows = []
    for num_envs in (256, 4096):
        raw = measure(num_envs, steps)["steps_per_s"]
        gym = gym_vector(num_envs, steps)
        rows.append(dict(num_envs=num_envs, raw_steps_per_s=raw, gym_steps_per_s=gym, gym_over_raw=gym / raw))
    single = gym_single(min(steps, 1000))
    lines = ["| envs | raw jitted env (steps/s) | Gymnasium vector env (steps/s) | Gymnasium / raw |",
             "|---:|---:|---:|---:|"]
    lines += [f"| {r['num_envs']} | {r['raw_steps_per_s']:.3g} | {r['gym_steps_per_s']:.3g} | {r['gym_over_raw']:.2f} |"
              for r in rows]
    lines += ["", f"Gymnasium single env (gymnasium.make, one step a call): {single:.0f} steps/s"]
    print("\n".join(lines))
    results = dict(machine=machine(), steps=steps, env=BENCH_ENV, rows=rows, single_env_steps_per_s=single,
                   seconds=time.perf_counter() - start)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(args.out, json.dumps(results, indent=1))
    print(f"wrote {args.out} ({results['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
