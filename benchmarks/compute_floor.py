"""Where the env step's time goes: the full step against versions with parts taken away.

    python benchmarks/compute_floor.py --num-envs 4096 --steps 1000
    python benchmarks/compute_floor.py --quick      # 300 steps (a quick look)

- full: the four-trajectory mix, noise sigma 2, 10 % dropout, window L = 50 (as throughput.py);
- no randomness: the same reset and step with every counter-based draw replaced by the constant
  0.5 (the hash and the inverse-CDF Gaussians gone, everything else kept);
- linear only, no randomness: one trajectory branch instead of four;
- UAV dynamics only: the lag, acceleration bound and limits on (envs, 3) arrays, the arithmetic
  floor of a point-mass step.
Jitted `lax.scan` over `vmap`, random actions drawn before timing, best of 5, compilation apart.
Prints a table, writes JSON (with the machine) and a PNG plot.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from unittest import mock

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import best_time, machine, measure  # noqa: E402

from uavland_jax import UAVLanding  # noqa: E402
from uavland_jax.env import random as env_random  # noqa: E402
from uavland_jax.env.dynamics import uav_step  # noqa: E402


def env_rate(num_envs: int, steps: int, constant_draws: bool, **env_kwargs) -> float:
    if not constant_draws:
        return measure(num_envs, steps, 5, **env_kwargs)["steps_per_s"]
    with mock.patch.object(env_random, "uniforms", lambda seed, counter, n: jnp.full(n, 0.5, jnp.float32)):
        return measure(num_envs, steps, 5, **env_kwargs)["steps_per_s"]  # traced (and timed) with the patch


def dynamics_rate(num_envs: int, steps: int) -> float:
    params = UAVLanding().params
    commands = jax.random.uniform(jax.random.key(1), (steps, num_envs, 3), minval=-3, maxval=3)
    start = (jnp.zeros((num_envs, 3)).at[:, 2].set(5.0), jnp.zeros((num_envs, 3)))

    def run(start, commands):
        def body(c, command):
            pos, vel = jax.vmap(uav_step, in_axes=(0, 0, 0, None))(c[0], c[1], command, params)
            return (pos, vel), pos[:, 2].sum()
        return jax.lax.scan(body, start, commands)[1].sum()

    jitted = jax.jit(run)
    return num_envs * steps / best_time(lambda: jitted(start, commands), 5)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--quick", action="store_true", help="300 steps (a quick look)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/compute_floor.json"))
    args = parser.parse_args()
    if args.quick:
        args.steps = 300
    if args.num_envs < 1 or args.steps < 1:
        parser.error("--num-envs and --steps must be positive")
    rows = [
        ("full step", env_rate(args.num_envs, args.steps, False)),
        ("no randomness", env_rate(args.num_envs, args.steps, True)),
        ("linear only, no randomness", env_rate(args.num_envs, args.steps, True, trajectory="linear")),
        ("UAV dynamics only", dynamics_rate(args.num_envs, args.steps)),
    ]
    full = rows[0][1]
    print(f"{args.num_envs} envs, {args.steps} steps\n\n| step | env steps/s | vs full |\n|---|---:|---:|")
    for name, rate in rows:
        print(f"| {name} | {rate:.3g} | {rate / full:.1f}x |")
    results = [dict(step=name, steps_per_s=rate, vs_full=rate / full) for name, rate in rows]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(dict(machine=machine(), num_envs=args.num_envs, steps=args.steps,
                                        results=results), indent=2))
    plot(results, args.num_envs, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


def plot(results, num_envs: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.barh([r["step"] for r in results][::-1], [r["steps_per_s"] for r in results][::-1])
    ax.set_xscale("log")
    ax.set(xlabel="env steps per second", title=f"Where the step's time goes ({num_envs} envs)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
