"""Env steps per second of the jitted JAX env under `lax.scan`, random actions.

    python benchmarks/env_throughput.py --num-envs 4096 --steps 1000
    python benchmarks/env_throughput.py --quick     # 256 and 4096 envs, 200 steps (a quick look)

Noise (sigma 2), dropout (10 %), an intermittent window (L = 50) and the four-trajectory mix are
on. Actions are drawn in bulk before timing (uniform in [-1, 1]) and streamed through the scan.
Each size is also measured, in the same run, with steady wind and gusts on, and with the wind and
the attitude plant with a one-step command delay (`DISTURBED`), each with its ratio to the calm env;
and what the task and the mix cost (`VARIANTS`): the landing task (Table 2 inside the step, as a Brax
agent steps it) against the tracking task, and the four-trajectory mix, plain and with the envs grouped by
trajectory (each env computes its own trajectory only: `env.vstep`), against random2 alone, each
pair measured in turn, `--pairs` times, the median ratio printed.
With the crazyflow extra, crazyflow's hb_x500 and cf2x_L250 (env/vehicles.py) are measured beside
the point mass too, and the same vehicle is stepped by crazyflow's own `Sim` (state control at
100 Hz, dynamics at 500 Hz, as ours) with as many worlds: simulated seconds per wall second, ours
(the whole env step: platform, sensors, reward) against crazyflow's (the vehicle alone).
Prints the tables, writes JSON (with the machine) and a PNG plot.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import jax
import jax.numpy as jnp

import uavland_jax
from uavland_jax import UAVLanding
from uavland_jax.env import PAPER_TRAJECTORIES, vehicles
from uavland_jax.env.groups import even_groups


def machine() -> dict:
    """The processor (with its family and model: hosts named alike can be generations apart), cores, jax."""
    cpu = {}
    try:
        with open("/proc/cpuinfo") as f:
            for key, _, value in (line.partition(":") for line in f if line.strip()):
                cpu.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    family = f", family {cpu['cpu family']} model {cpu['model']}" if "cpu family" in cpu and "model" in cpu else ""
    name = cpu.get("model name", platform.processor() or "unknown")
    return {"cpu": name + family, "cores": os.cpu_count(), "jax": jax.__version__, "backend": jax.default_backend(),
            "uavland_jax": uavland_jax.__version__}


# The benchmarks' env: the four-trajectory mix with noise, dropout and an intermittent window on.
BENCH_ENV = dict(trajectory=PAPER_TRAJECTORIES, noise_std=2.0, dropout_prob=0.1, window_len=50)
DISTURBED = {"wind 4 m/s + gusts": dict(wind_speed=4.0),
             "wind + attitude plant + delay 1": dict(wind_speed=4.0, plant="attitude", command_delay=1)}
CRAZYFLOW = ("hb_x500", "cf2x_L250") if vehicles.available() else ()
DISTURBED |= {f"crazyflow {name}": dict(plant=name) for name in CRAZYFLOW}

# Each pair's ratio is the first's steps/s over the second's, measured one after the other.
VARIANTS = {"landing / tracking (mix)": (dict(task=("landing",)), dict(task=("tracking",))),
            "mix / random2 (landing)": (dict(task=("landing",)), dict(task=("landing",), trajectory="random2")),
            "mix grouped by trajectory / random2 (landing)": (dict(task=("landing",), grouped=True),
                                                             dict(task=("landing",), trajectory="random2"))}


def measure(num_envs: int, steps: int, repeats: int = 3, grouped: bool = False, **env_kwargs) -> dict:
    """Best-of-`repeats` env steps/s of jitted vmap(env.step) under lax.scan (the first call,
    compilation included, timed apart); `grouped`: the envs grouped by trajectory (env.vstep with
    even groups, env/groups.py). `env_kwargs` override BENCH_ENV."""
    env = UAVLanding(**dict(BENCH_ENV, **env_kwargs))
    actions = jax.random.uniform(jax.random.key(1), (steps, num_envs, env.action_size), minval=-1, maxval=1)
    groups = even_groups(num_envs, len(env.trajectory_names)) if grouped else None

    def step(state, action):
        return env.vstep(state, action, groups)

    @jax.jit
    def run(state, actions):
        def body(s, a):
            s = step(s, a)
            return s, s.reward.sum()
        state, rewards = jax.lax.scan(body, state, actions)
        return state, rewards.sum()

    seeds = jax.random.bits(jax.random.key(0), (num_envs,), jnp.uint32)
    state = jax.jit(lambda s: env.vreset_from_seed(s, None, groups))(seeds)
    best, first = best_time(lambda: run(state, actions), repeats)
    return {"num_envs": num_envs, "steps": steps, "seconds": best, "first_call_s": first,
            "steps_per_s": num_envs * steps / best}


def best_time(fn, repeats: int = 3) -> tuple[float, float]:
    """(best of `repeats` seconds, first call seconds) of a jitted `fn()`."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best, first


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[4096])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--quick", action="store_true", help="256 and 4096 envs, 200 steps (a quick look)")
    parser.add_argument("--pairs", type=int, default=3, help="times each pair of VARIANTS is measured in turn")
    parser.add_argument("--out", default="benchmarks/results/env_throughput.json")
    args = parser.parse_args()
    if args.quick:
        args.num_envs, args.steps = [256, 4096], 200
    if min(args.num_envs) < 1 or args.steps < 1 or args.pairs < 1:
        parser.error("--num-envs, --steps and --pairs must be positive")
    rows = [measure(n, args.steps) for n in args.num_envs]
    disturbed = {label: [measure(n, args.steps, **fields) for n in args.num_envs]
                 for label, fields in DISTURBED.items()}
    print("| envs | steps/s | best of 3 (s) | first call (s) | " + " | ".join(f"{k} (x calm)" for k in DISTURBED)
          + " |\n|---:|---:|---:|---:|" + "---:|" * len(DISTURBED))
    for i, r in enumerate(rows):
        others = " | ".join(f"{d[i]['steps_per_s']:.3g} ({d[i]['steps_per_s'] / r['steps_per_s']:.2f})"
                            for d in disturbed.values())
        print(f"| {r['num_envs']} | {r['steps_per_s']:.3g} | {r['seconds']:.3f} | {r['first_call_s']:.2f} | {others} |")
    variants = {label: [variant_ratio(n, args.steps, args.pairs, *pair) for n in args.num_envs]
                for label, pair in VARIANTS.items()}
    print("\n| envs | " + " | ".join(f"{k}: steps/s, ratio (median of {args.pairs})" for k in VARIANTS)
          + " |\n|---:|" + "---:|" * len(VARIANTS))
    for i, n in enumerate(args.num_envs):
        cells = [f"{v[i]['first']:.3g} / {v[i]['second']:.3g} = {v[i]['ratio']:.2f}" for v in variants.values()]
        print(f"| {n} | " + " | ".join(cells) + " |")
    sims = {name: [sim_seconds(name, n, args.steps, disturbed[f"crazyflow {name}"][i]["steps_per_s"])
                   for i, n in enumerate(args.num_envs)] for name in CRAZYFLOW}
    if sims:
        print("\n| vehicle | worlds | simulated s per wall s: ours (env step) | crazyflow's Sim | ours / Sim |"
              "\n|---|---:|---:|---:|---:|")
        for name, side in sims.items():
            for r in side:
                print(f"| {name} | {r['worlds']} | {r['ours']:.3g} | {r['sim']:.3g} | {r['ours'] / r['sim']:.2f} |")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump({"machine": machine(), "results": rows, "disturbed": disturbed, "variants": variants,
                   "crazyflow_sim": sims}, f, indent=2)
    png = os.path.splitext(args.out)[0] + ".png"
    plot(rows, png)
    print(f"wrote {args.out} and {png}")


def sim_seconds(name: str, worlds: int, steps: int, ours_steps_per_s: float) -> dict:
    """Simulated seconds per wall second of crazyflow's Sim stepping `worlds` copies of drone
    `name` for `steps` of our 50 ms steps (hover setpoints, best of 3), beside ours from our steps/s."""
    sim = vehicles.crazyflow_sim(name, worlds)
    command = jnp.zeros((worlds, 1, 16)).at[..., 2].set(1.0).at[..., 12].set(1.0)  # hold 1 m, level
    per_step = round(0.05 * vehicles.DYNAMICS_HZ)

    def run():
        for _ in range(steps):
            sim.state_control(command)
            sim.step(per_step)
        return sim.data.states.pos

    best, _ = best_time(run)
    return {"worlds": worlds, "ours": ours_steps_per_s * 0.05, "sim": worlds * steps * 0.05 / best}


def variant_ratio(num_envs: int, steps: int, pairs: int, first: dict, second: dict) -> dict:
    """The median over `pairs` of first's steps/s over second's, each pair measured back to back
    (the machine's load drifts; a ratio of neighbours is steadier than one of two runs' bests)."""
    runs = [(measure(num_envs, steps, **first)["steps_per_s"], measure(num_envs, steps, **second)["steps_per_s"])
            for _ in range(pairs)]
    ratios = sorted(a / b for a, b in runs)
    return {"num_envs": num_envs, "first": statistics.median(a for a, _ in runs),
            "second": statistics.median(b for _, b in runs), "ratio": statistics.median(ratios), "ratios": ratios}


def plot(rows, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog([r["num_envs"] for r in rows], [r["steps_per_s"] for r in rows], marker="o")
    ax.set(xlabel="parallel envs", ylabel="env steps per second", title=f"JAX env ({os.cpu_count()} CPU cores)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
