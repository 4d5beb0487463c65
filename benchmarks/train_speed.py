"""DDPG updates per second, and wall time from a cold start to 90 % landing on every trajectory
for our trainer, Brax's SAC and Brax's PPO on the same registered environment; for ours also to
the robust landing targets (sigma 0 / 1 / 2 / 4: 99.5 / 98 / 97 / 95 % on every trajectory).

    python benchmarks/train_speed.py            # all three, up to --budget s of training each
    python benchmarks/train_speed.py --quick    # updates/s, our trainer to 90 % at sigma 0 (under a minute)

All three train on the four-trajectory mix in the landing task and are timed to 90 % landing at
sigma 0. Ours is `python train.py --algo ddpg`'s trainer and training mix (Kalman filter + actor for
vx, vy; Table 2 for vz; sigma 0-4 and windows mixed per episode: trained on sigma 0 alone, it
learned and then collapsed). Brax's peers learn vx, vy on the raw observation, with Table 2
inside the env (agents/brax_peers.py), at sigma 0 only: a memoryless policy on raw readings
gains nothing from noisy episodes. Every run is evaluated on fresh greedy sigma-0 episodes
(256 per trajectory: ours exactly, Brax's evaluator 1024 from the mix)
and the clock excludes evaluation but counts everything else, compilation included. Compilation
and start-up are also reported apart, estimated the same way for all three: the time to the
first evaluation beyond what its env steps cost at the median rate of the later intervals.
Ours is evaluated at the four sigmas and trains on until its actor meets the robust targets
(ROBUST) or the budget ends: an actor that meets them on 256 episodes a cell is evaluated again
on 1000 fresh episodes a cell, as eval.py does, and the run stops only if those confirm it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]
from env_throughput import best_time, machine  # noqa: E402

from uavland_jax import UAVLanding  # noqa: E402
from uavland_jax.agents import brax_peers  # noqa: E402
from uavland_jax.agents.off_policy import ReplayConfig  # noqa: E402
from uavland_jax.env import PAPER_TRAJECTORIES  # noqa: E402
from uavland_jax.evaluation.protocols import landing_grid  # noqa: E402
from uavland_jax.training import TrainArgs, build, fit  # noqa: E402
from uavland_jax.training.loop import epochs  # noqa: E402

TARGET = 0.9
EVAL_EPISODES = 256  # per trajectory
ROBUST = {0.0: 0.995, 1.0: 0.98, 2.0: 0.97, 4.0: 0.95}  # landing targets per sigma, every trajectory
CONFIRM_EPISODES = 1000


def updates_per_second(num_updates: int) -> dict:
    """DDPG updates/s at batch 256 with Table 1's widths (30), sampling from a filled buffer."""
    args = TrainArgs(replay=ReplayConfig(updates_per_step=0), steps_per_epoch=50)
    trainer, _ = build(args)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    state, _ = jax.jit(trainer.epoch)(state)  # 12 800 transitions, past the 10 000 warm-up
    keys = jax.random.split(jax.random.PRNGKey(1), num_updates)
    run = jax.jit(lambda s, k: jax.lax.scan(trainer._update, (s.agent, s.buffer), k)[1]["critic_loss"].sum())
    best, first = best_time(lambda: run(state, keys), 3)
    return {"batch_size": args.replay.batch_size, "hidden": args.ddpg.hidden, "updates": num_updates,
            "updates_per_s": num_updates / best, "first_call_s": first}


def ours(budget_s: float, eval_every: int, robust_targets: bool = True) -> dict:
    """train.py's trainer and loop (training.fit) until every trajectory meets ROBUST (or, without
    `robust_targets`, TARGET at sigma 0), or the budget ends; the time to TARGET is recorded on the way."""
    start = time.perf_counter()
    args = TrainArgs()
    trainer, eval_env = build(args)  # exploring over train.py's 4 M env steps, trained on past them if need be
    steps_per_epoch, _ = epochs(trainer, args.total_steps)
    goal = ROBUST if robust_targets else {0.0: TARGET}
    sigmas, targets = tuple(goal), np.asarray(list(goal.values()))

    compiled = jax.jit(lambda p, k, n: landing_grid(eval_env, trainer.controller(p, eval_env), k, sigmas, n),
                       static_argnums=2)

    def grid(params, key, episodes):  # landing per (trajectory, sigma)
        return np.asarray(compiled(params, key, episodes))
    evals, eval_s = [], 0.0

    def on_record(record, state) -> bool:
        nonlocal eval_s
        epoch_index = record["env_steps"] // steps_per_epoch
        if epoch_index % eval_every:
            return False
        tick = time.perf_counter()
        params = jax.tree.map(lambda x: x[0], trainer.policy_params(state))  # the run's one agent
        cells = grid(params, jax.random.PRNGKey(epoch_index), EVAL_EPISODES)
        eval_s += time.perf_counter() - tick
        train_s = time.perf_counter() - start - eval_s
        met = bool((cells >= targets).all())
        entry = dict(step=record["env_steps"], train_s=train_s, robust=False,
                     landing=dict(zip(eval_env.trajectory_names, map(float, cells[:, 0]))),
                     by_sigma={f"{s:g}": dict(zip(eval_env.trajectory_names, map(float, cells[:, i])))
                               for i, s in enumerate(sigmas)})
        if met and robust_targets:  # confirmed on fresh episodes (another key), as many as eval.py's cells
            tick = time.perf_counter()
            confirm = grid(params, jax.random.PRNGKey(10**6 + epoch_index), CONFIRM_EPISODES)
            eval_s += time.perf_counter() - tick
            entry["robust"] = bool((confirm >= targets).all())
            entry["confirmation"] = {f"{s:g}": float(confirm[:, i].min()) for i, s in enumerate(sigmas)}
        evals.append(dict(entry, eval_s=eval_s))
        return (met and not robust_targets) or entry["robust"] or train_s > budget_s

    fit(trainer, eval_env, dataclasses.replace(args, total_steps=2**31 - 2 * steps_per_epoch), on_record=on_record,
        evaluate=False)
    return dict(evals=evals, eval_every_steps=eval_every * steps_per_epoch)


def brax(algo: str, budget_s: float, num_timesteps: int, num_evals: int) -> dict:
    env = UAVLanding(trajectory=PAPER_TRAJECTORIES, action_dims=2)
    evals = []
    brax_peers.train(algo, env, num_timesteps, num_evals, num_eval_envs=4 * EVAL_EPISODES,
                     progress=brax_peers.timed_progress(env.trajectory_names, TARGET, budget_s, evals.append))
    return dict(evals=evals, eval_every_steps=num_timesteps // max(num_evals - 1, 1))


def summarize(run: dict) -> dict:
    """Time to target, the start-up estimate and the final landing of one run's evaluations."""
    evals = run["evals"]
    reached = next((e for e in evals if min(e["landing"].values()) >= TARGET), None)
    robust = next((e for e in evals if e.get("robust")), None)
    # Start-up (compilation, buffer prefill): the first trained evaluation's time beyond what
    # its env steps cost at the median steady-state rate of the later intervals.
    trained = [e for e in evals if e["step"] > 0]
    startup_s = None
    if len(trained) >= 3:
        per_step = statistics.median((b["train_s"] - a["train_s"]) / (b["step"] - a["step"])
                                     for a, b in zip(trained, trained[1:]))
        startup_s = max(trained[0]["train_s"] - per_step * trained[0]["step"], 0.0)
    return dict(run, time_to_target_s=reached["train_s"] if reached else None,
                time_to_robust_s=robust["train_s"] if robust else None,
                steps_to_target=reached["step"] if reached else None, startup_s=startup_s,
                last_landing=evals[-1]["landing"] if evals else {}, train_s=evals[-1]["train_s"] if evals else 0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="updates/s and our trainer only, 30 s budget")
    parser.add_argument("--budget", type=float, default=300.0, help="seconds of training per algorithm at most")
    parser.add_argument("--updates", type=int, default=4000, help="updates timed for the updates/s figure")
    parser.add_argument("--algos", nargs="*", default=["ours", "brax-sac", "brax-ppo"],
                        choices=["ours", "brax-sac", "brax-ppo"], help="none: updates/s only")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/train_speed.json"))
    args = parser.parse_args()
    if args.quick:
        args.budget, args.updates = 30.0, 1000
        args.algos = [a for a in args.algos if a == "ours"]
    if args.budget <= 0 or args.updates < 1:
        parser.error("--budget and --updates must be positive")

    updates = updates_per_second(args.updates)
    print(f"DDPG updates: {updates['updates_per_s']:.0f} per s (batch {updates['batch_size']}, "
          f"hidden {updates['hidden']}; first call {updates['first_call_s']:.1f} s)", flush=True)
    runs = {}
    for algo in args.algos:
        if algo == "ours":
            run = ours(args.budget, eval_every=2, robust_targets=not args.quick)
        elif algo == "brax-sac":
            run = brax(algo, args.budget, num_timesteps=4_000_000, num_evals=200)
        else:
            run = brax(algo, args.budget, num_timesteps=100_000_000, num_evals=200)
        runs[algo] = summarize(run)
        r = runs[algo]
        reached = (f"after {r['time_to_target_s']:.1f} s" if r["time_to_target_s"] is not None
                   else f"not reached in {r['train_s']:.0f} s")
        print(f"{algo}: {int(100 * TARGET)} % landing on every trajectory {reached}", flush=True)
        if algo == "ours" and not args.quick:
            print(robust_line(r), flush=True)

    print(f"\n| algorithm | time to {int(100 * TARGET)} % (s) | env steps | compilation and start-up (s, est.) | "
          f"evaluated every (env steps) | last landing (%) |\n|---|---:|---:|---:|---:|---|")
    for algo, r in runs.items():
        t = f"{r['time_to_target_s']:.1f}" if r["time_to_target_s"] is not None else f"> {r['train_s']:.0f}"
        steps = f"{r['steps_to_target']}" if r["steps_to_target"] is not None else "-"
        comp = f"{r['startup_s']:.1f}" if r["startup_s"] is not None else "-"
        last = " / ".join(f"{100 * v:.0f}" for v in r["last_landing"].values())
        print(f"| {algo} | {t} | {steps} | {comp} | {r['eval_every_steps']} | {last} |")
    ours_t = runs.get("ours", {}).get("time_to_target_s")
    for algo in ("brax-sac", "brax-ppo"):
        other = runs.get(algo, {}).get("time_to_target_s")
        if ours_t and other:
            print(f"{algo} / ours: {other / ours_t:.1f}x")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(dict(machine=machine(), target=TARGET, eval_episodes=EVAL_EPISODES,
                                        updates=updates, runs=runs), indent=2))
    plot(runs, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


def robust_line(run: dict) -> str:
    """Time to the robust targets (confirmed on 1000 episodes a cell), and the refuted tries."""
    goal = " / ".join(f"{100 * v:g}" for v in ROBUST.values())
    lowest = lambda cells: " / ".join(f"{100 * v:.1f}" for v in cells.values())  # noqa: E731
    tries = [e for e in run["evals"] if "confirmation" in e]
    refuted = "; ".join(f"{e['train_s']:.1f} s: {lowest(e['confirmation'])}" for e in tries if not e["robust"])
    refuted = f" (met on 256 episodes but refuted on 1000, lowest trajectory: {refuted})" if refuted else ""
    if run["time_to_robust_s"] is None:
        last = {s: min(v.values()) for s, v in run["evals"][-1]["by_sigma"].items()}
        return (f"ours: robust targets ({goal} % at sigma {' / '.join(f'{s:g}' for s in ROBUST)}) not met in "
                f"{run['train_s']:.0f} s{refuted}; the last evaluation's lowest trajectory: {lowest(last)} %")
    return (f"ours: robust targets ({goal} %) met after {run['time_to_robust_s']:.1f} s, confirmed on "
            f"{CONFIRM_EPISODES} episodes a cell (lowest trajectory {lowest(tries[-1]['confirmation'])} %){refuted}")


def plot(runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for algo, r in runs.items():
        ax.plot([e["train_s"] for e in r["evals"]], [100 * min(e["landing"].values()) for e in r["evals"]],
                marker=".", label=algo)
    ax.axhline(100 * TARGET, color="grey", lw=0.8, ls="--")
    ax.set(xlabel="training wall time, evaluation excluded (s)", ylabel="landing, worst trajectory (%)",
           title="Time to solve, sigma 0, four-trajectory mix")
    if runs:  # updates/s only (--algos with none): an empty plot
        ax.legend()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    main()
