"""Env steps per second against the number of parallel envs: our jitted JAX env under
`lax.scan`, the same dynamics vectorised in NumPy, and a one-env-at-a-time Python loop in the
style of a Gymnasium env; also the JAX env with the PID and with the DDPG hybrid policy (Kalman
filter + actor) in the loop.

    python benchmarks/throughput.py            # 1, 16, 256, 4096, 16384 envs
    python benchmarks/throughput.py --quick    # a smaller sweep, under a minute

Noise (sigma 2), 10 % dropout, an intermittent window (L = 50) and the four-trajectory mix are
on; actions are uniform in [-1, 1], drawn before timing. Every size runs every implementation
in this one process, so the ratios hold on a noisy machine. Prints a table, writes JSON (with
the machine) and a PNG plot.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import BENCH_ENV, best_time, machine, measure  # noqa: E402

from uavland_jax import UAVLanding  # noqa: E402
from uavland_jax.agents.registry import make_agent  # noqa: E402
from uavland_jax.control import hybrid_controller, pid_controller  # noqa: E402
from uavland_jax.env.numpy_reference import GymStyleEnv, NumpyEnvs  # noqa: E402
from uavland_jax.rollout import rollout  # noqa: E402


def jax_env(num_envs: int, steps: int, repeats: int) -> tuple[float, float]:
    """(steps/s, first call s) of vmap(env.step) under lax.scan."""
    result = measure(num_envs, steps, repeats)
    return result["steps_per_s"], result["first_call_s"]


def jax_controller(num_envs: int, steps: int, repeats: int, which: str) -> tuple[float, float]:
    """(steps/s, first call s) of a rollout with the PID or the hybrid DDPG policy deciding."""
    env = UAVLanding(action_dims=3, **BENCH_ENV)
    if which == "pid":
        controller = pid_controller(env)
    else:
        agent = make_agent("ddpg", env.params, total_steps=1)
        params = agent.policy_params(agent.init(jax.random.split(jax.random.key(2))))
        controller = hybrid_controller(env, agent.policy, lambda x: agent.greedy(params, x))
    run = jax.jit(lambda key: rollout(env, controller, key, num_envs, steps)["dist"].sum())
    best, first = best_time(lambda: run(jax.random.key(0)), repeats)
    return num_envs * steps / best, first


def numpy_envs(num_envs: int, min_seconds: float) -> float:
    envs = NumpyEnvs(UAVLanding(**BENCH_ENV).params)
    envs.reset(np.random.default_rng(0).integers(0, 2**32, num_envs, dtype=np.uint32))
    actions = np.random.default_rng(1).uniform(-1, 1, (64, num_envs, 2)).astype(np.float32)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_seconds or steps == 0:
        envs.step(actions[steps % 64])
        steps += 1
    return num_envs * steps / (time.perf_counter() - t0)


def python_loop(num_envs: int, min_seconds: float) -> float:
    params = UAVLanding(**BENCH_ENV).params
    envs = [GymStyleEnv(params) for _ in range(num_envs)]
    for i, env in enumerate(envs):
        env.reset(i)
    actions = np.random.default_rng(1).uniform(-1, 1, (64, 2)).astype(np.float32)
    done_steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_seconds or done_steps == 0:
        for i, env in enumerate(envs):
            env.step(actions[(done_steps + i) % 64])
        done_steps += 1
    return num_envs * done_steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 16, 256, 4096, 16384])
    parser.add_argument("--steps", type=int, default=500, help="scan length of the JAX measurements")
    parser.add_argument("--seconds", type=float, default=2.0, help="least time per NumPy / Python measurement")
    parser.add_argument("--quick", action="store_true", help="1, 256 and 4096 envs, short runs (a quick look)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/throughput.json"))
    args = parser.parse_args()
    if args.quick:
        args.num_envs, args.steps, args.seconds = [1, 256, 4096], 200, 0.5
    if min(args.num_envs) < 1 or args.steps < 1 or args.seconds <= 0:
        parser.error("--num-envs, --steps and --seconds must be positive")

    rows = []
    header = "| envs | JAX env | NumPy | Python loop | JAX / NumPy | JAX / Python | JAX + PID | JAX + DDPG policy |"
    print(header + "\n|" + "---:|" * 8)
    for n in args.num_envs:
        jax_rate, first = jax_env(n, args.steps, 3)
        row = dict(num_envs=n, jax=jax_rate, jax_first_call_s=first, numpy=numpy_envs(n, args.seconds),
                   python=python_loop(n, args.seconds), jax_pid=jax_controller(n, args.steps, 2, "pid")[0],
                   jax_ddpg=jax_controller(n, args.steps, 2, "ddpg")[0])
        rows.append(row)
        print(f"| {n} | {row['jax']:.3g} | {row['numpy']:.3g} | {row['python']:.3g} | {row['jax'] / row['numpy']:.0f}x "
              f"| {row['jax'] / row['python']:.0f}x | {row['jax_pid']:.3g} | {row['jax_ddpg']:.3g} |", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": machine(), "settings": {k: str(v) for k, v in BENCH_ENV.items()},
                                    "results": rows}, indent=2))
    plot(rows, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    envs = [r["num_envs"] for r in rows]
    for key, label in [("jax", "JAX env (lax.scan)"), ("jax_pid", "JAX env + PID"),
                       ("jax_ddpg", "JAX env + DDPG policy"),
                       ("numpy", "NumPy, vectorised"), ("python", "Python loop, one env at a time")]:
        ax.loglog(envs, [r[key] for r in rows], marker="o", label=label)
    ax.set(xlabel="parallel envs", ylabel="env steps per second", title=f"Throughput ({os.cpu_count()} CPU cores)")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
