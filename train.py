"""Train the hybrid tracking-and-landing policy with DDPG: python train.py --num-envs 256

One jitted epoch (a lax.scan over vectorised env steps, replay writes and updates) at a time;
between epochs this loop shows progress, logs to TensorBoard and metrics.jsonl in the run
folder, evaluates landing success and writes checkpoints. `--num-seeds K` trains K agents in
one vmapped jit. `--resume` continues the run in --run-dir from its last checkpoint.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import sys
import time
from pathlib import Path
from typing import Literal

import jax
import numpy as np

import uavland_jax
from uavland_jax.agents import brax_peers
from uavland_jax.agents.ddpg import DDPGConfig, Trainer
from uavland_jax.agents.dqn import HIERARCHIES, DQNTrainer
from uavland_jax.checkpoint import CheckpointError, latest_step, load_meta, load_state, save
from uavland_jax.cli import fail, parse
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env import EnvParams, UAVLanding
from uavland_jax.env.params import LANDING, TRACKING
from uavland_jax.parallel import make_mesh
from uavland_jax.run_log import RunLog, progress_bar

TRAJECTORIES = ("linear", "circular", "random1", "random2")
# The continuous-action family: what each --algo changes in DDPGConfig (see the README's comparison).
ALGOS = {
    "ddpg": dict(terminal="crash"),  # the paper's hybrid: DDPG for vx, vy, Table 2 for vz
    "ddpg-2d": dict(terminal="crash", vertical="fixed"),  # DDPG for vx, vy, a fixed-rate descent while aligned
    "ddpg-3d": dict(vertical="actor", reward="landing", terminal="both"),  # DDPG flies vz too, no rules
    "td3": dict(terminal="crash", twin_critics=True, policy_delay=2, target_noise=0.2),  # the hybrid, learned by TD3
    # agents/dqn.py: discrete velocity commands; --explore-std becomes epsilon-greedy's 1.0 -> 0.05
    "dqn-single": dict(reward="landing", explore_std_start=1.0, explore_std_end=0.05),
    "dqn-multi": dict(reward="landing", explore_std_start=1.0, explore_std_end=0.05),
}
EVAL_SIGMAS = (0.0, 1.0, 2.0, 4.0)


@dataclasses.dataclass(frozen=True)
class TrainArgs:
    """Train the hybrid DDPG policy (§3): the actor flies vx, vy; Table 2 flies vz."""

    algo: Literal["ddpg", "ddpg-2d", "ddpg-3d", "td3", "dqn-single", "dqn-multi", "brax-sac", "brax-ppo"] = "ddpg"
    """ddpg: the paper's hybrid; ddpg-2d: fixed-rate descent instead of Table 2; ddpg-3d: the actor flies vz too; td3: the hybrid by TD3; dqn-single, dqn-multi: DQN over discrete velocity commands, one network or an align/descend pair; brax-sac, brax-ppo: Brax's own agents and settings (agents/brax_peers.py; a --num-envs other than 256 overrides theirs) on the raw observation, Table 2 in the env"""
    num_envs: int = 256
    """parallel environments per agent"""
    total_steps: int = 4_000_000
    """env steps per agent (all envs together)"""
    time_budget: float | None = None
    """seconds: stop at the first epoch past this (the run is then not step-reproducible)"""
    seed: int = 0
    """seed of the networks, the envs and the exploration"""
    num_seeds: int = 1
    """independent agents trained at once in one vmapped jit"""
    trajectory: Literal["all", "linear", "circular", "random1", "random2"] = "all"
    """platform trajectory; 'all' mixes the four per episode"""
    noise_std: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0)
    """sensor noise sigma (m, m/s), one drawn per episode"""
    window_len: tuple[int, ...] = (0, 20, 50)
    """intermittent-window length L (steps), one drawn per episode"""
    task: tuple[Literal["landing", "tracking"], ...] = ("landing", "landing", "landing", "tracking")
    """the task of each episode, drawn uniformly from this tuple per episode (repeat a name to weigh it): landing (from 5 m, descending) or tracking (altitude held at 5 m for 30 s)"""
    faithful: bool = False
    """the paper's variant: memoryless raw observations, symmetric critic, no vertical priority"""
    filter_priors: bool = True
    """the filter knows the UAV starts at rest at 5 m and the platform's top is at z = 0"""
    noise_inflation: float = KalmanConfig.noise_inflation
    """the filter's measurement sigma is this times its online estimate of the sensor's sigma"""
    hidden: int = 30
    """width of FC1 and FC3 (Table 1)"""
    gamma: float = 0.95
    """discount per 0.05 s step"""
    tau: float = 0.005
    """soft target update (Eq. 9)"""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor"""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic"""
    batch_size: int = 256
    """uniform minibatch from the replay buffer"""
    buffer_size: int = 200_000
    """replay capacity, transitions"""
    explore_std: tuple[float, float] = (0.3, 0.05)
    """Eq. 6: Gaussian action noise (units of the [-1, 1] action) at the start and the end of its decay"""
    explore_decay: float = 1.0
    """fraction of --total-steps over which the noise decays linearly"""
    updates_per_step: int = 8
    """gradient updates per vectorised env step"""
    terminal: Literal["none", "crash", "both"] | None = None
    """episode ends that stop bootstrapping (a crash ends all future reward; a landing may count as continued tracking); default: crash, both for ddpg-3d"""
    warmup: int = 10_000
    """transitions in the replay buffer before the first update"""
    steps_per_epoch: int = 100
    """vectorised env steps per jitted epoch"""
    devices: int | None = None
    """devices to split the envs and minibatches over (default: all of jax.devices())"""
    eval_every: int = 20
    """epochs between landing evaluations"""
    eval_episodes: int = 64
    """episodes per (trajectory, sigma) cell of the in-training evaluation"""
    checkpoint_every: int = 100
    """epochs between checkpoints (one is always written at the end)"""
    run_dir: Path = Path("runs/ddpg")
    resume: bool = False
    """continue the run in --run-dir from its last checkpoint (its saved settings win)"""


def build(args: TrainArgs) -> tuple[Trainer, UAVLanding]:
    """The trainer and the env its evaluation episodes run in; ValueError on bad settings."""
    trajectory = TRAJECTORIES if args.trajectory == "all" else (args.trajectory,)
    params = EnvParams(mode=args.task, action_dims=3, trajectory=trajectory,
                       noise_std=args.noise_std, window_len=args.window_len)
    ddpg = DDPGConfig(
        hidden=args.hidden, gamma=args.gamma, tau=args.tau, actor_lr=args.actor_lr, critic_lr=args.critic_lr,
        batch_size=args.batch_size, buffer_size=args.buffer_size, updates_per_step=args.updates_per_step,
        explore_std_start=args.explore_std[0], explore_std_end=args.explore_std[1],
        explore_decay_steps=max(int(args.explore_decay * args.total_steps), 1),
        warmup=args.warmup,
        filter="none" if args.faithful else "kalman", asymmetric=not args.faithful,
        vertical_priority=not args.faithful)
    ddpg = dataclasses.replace(ddpg, **ALGOS[args.algo])
    if args.terminal is not None:
        ddpg = dataclasses.replace(ddpg, terminal=args.terminal)
    kalman = KalmanConfig(noise_inflation=args.noise_inflation)
    if not args.filter_priors:
        kalman = dataclasses.replace(kalman, known_start=False, platform_top=None)
    make = functools.partial(DQNTrainer, hierarchy=HIERARCHIES[args.algo]) if args.algo in HIERARCHIES else Trainer
    trainer = make(UAVLanding(params), ddpg, args.num_envs, args.steps_per_epoch, kalman, make_mesh(args.devices))
    return trainer, UAVLanding(params)


def validate(args: TrainArgs) -> None:
    def require(ok, message):
        if not ok:
            raise ValueError(message)

    require(args.num_envs >= 1, f"--num-envs must be positive, got {args.num_envs}")
    require(args.total_steps >= 1, f"--total-steps must be positive, got {args.total_steps}")
    require(args.num_seeds >= 1, f"--num-seeds must be positive, got {args.num_seeds}")
    require(args.steps_per_epoch >= 1, f"--steps-per-epoch must be positive, got {args.steps_per_epoch}")
    require(args.eval_every >= 1 and args.checkpoint_every >= 1, "--eval-every and --checkpoint-every must be positive")
    require(args.eval_episodes >= 1, f"--eval-episodes must be positive, got {args.eval_episodes}")
    require(args.time_budget is None or args.time_budget > 0, "--time-budget must be positive")
    require(0 < args.explore_decay <= 1, f"--explore-decay must be in (0, 1], got {args.explore_decay}")
    require(args.noise_inflation > 0, f"--noise-inflation must be positive, got {args.noise_inflation}")


def args_from_meta(meta: dict) -> TrainArgs:
    saved = dict(meta["args"])
    saved["run_dir"] = Path(saved["run_dir"])
    for name in ("noise_std", "window_len", "explore_std", "task"):
        saved[name] = tuple(saved[name])
    return TrainArgs(**saved)


def main(argv=None) -> int:
    args = parse(TrainArgs, argv, description=__doc__.splitlines()[0])
    run_dir = args.run_dir
    if run_dir.exists() and not run_dir.is_dir():
        fail(f"--run-dir {run_dir} is a file, not a folder")
    checkpoints = run_dir / "checkpoints"
    resume = None
    if args.resume:
        try:
            resume = load_meta(checkpoints)
        except CheckpointError as error:
            fail(f"cannot resume: {error}")
        # The saved settings win, except this invocation's time budget and devices.
        try:
            saved = args_from_meta(resume[1])
        except (KeyError, TypeError) as error:
            fail(f"cannot resume: the checkpoint's settings do not fit this version of train.py ({error})")
        args = dataclasses.replace(saved, run_dir=run_dir, time_budget=args.time_budget, devices=args.devices)
    elif latest_step(checkpoints) is not None:
        fail(f"{run_dir} already holds a run; pass --resume to continue it or choose another --run-dir")
    if args.algo in brax_peers.TRAINERS:
        return train_brax(args)
    try:
        validate(args)
        trainer, eval_env = build(args)
    except ValueError as error:
        fail(str(error))
    return train(args, trainer, eval_env, resume)


def train_brax(args: TrainArgs) -> int:
    """Brax's SAC or PPO, unchanged (agents/brax_peers.py), on the same env mix; the final policy
    is saved as a checkpoint that eval.py reads like any other run."""
    if args.resume or args.num_seeds != 1 or args.time_budget is not None:
        fail(f"--algo {args.algo} runs Brax's own loop: no --resume, --num-seeds or --time-budget")
    try:
        validate(args)
        trajectory = TRAJECTORIES if args.trajectory == "all" else (args.trajectory,)
        env = UAVLanding(EnvParams(mode=args.task, action_dims=2, trajectory=trajectory,
                                   noise_std=args.noise_std, window_len=args.window_len))
    except ValueError as error:
        fail(str(error))
    args.run_dir.mkdir(parents=True, exist_ok=True)
    log, start = RunLog(args.run_dir), time.perf_counter()

    def on_eval(record):  # Brax's evaluator, greedy, on the training mix
        landing = {f"eval/landing_{t}": 100 * v for t, v in record["landing"].items()}
        log.write(dict(env_steps=record["step"], wall_s=time.perf_counter() - start, train_s=record["train_s"], **landing))
        print(f"{record['step']} env steps, {record['train_s']:.0f} s: landing (%) "
              + " / ".join(f"{v:.0f}" for v in landing.values()), flush=True)

    num_evals = max(2, min(50, args.total_steps // 100_000))
    progress = brax_peers.timed_progress(env.trajectory_names, float("inf"), float("inf"), on_eval)
    overrides = {} if args.num_envs == TrainArgs.num_envs else dict(num_envs=args.num_envs)  # else Brax's settings'
    _, params, _ = brax_peers.train(args.algo, env, args.total_steps, num_evals, seed=args.seed, num_eval_envs=256,
                                    progress=progress, **overrides)
    log.close()
    meta = dict(package_version=uavland_jax.__version__, args=_jsonable(dataclasses.asdict(args)),
                env=_jsonable(dataclasses.asdict(env.params)))
    path = save(args.run_dir / "checkpoints", args.total_steps, brax_peers.policy_state(params), meta)
    print(f"{time.perf_counter() - start:.1f} s in all; final checkpoint: {path}")
    return 0


def train(args: TrainArgs, trainer: Trainer, eval_env: UAVLanding, resume: tuple[int, dict] | None = None) -> int:
    """Runs (or, given the (step, meta) of a checkpoint, continues) a training run; returns the exit code."""
    start_step, saved_meta = resume if resume is not None else (None, {})
    wall_start = time.perf_counter()
    run_dir, checkpoints = args.run_dir, args.run_dir / "checkpoints"
    run_dir.mkdir(parents=True, exist_ok=True)
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.num_seeds)
    init = jax.jit(jax.vmap(trainer.init))
    if start_step is None:
        state = init(keys)
    else:
        try:
            state = load_state(checkpoints, start_step, jax.eval_shape(init, keys))
        except CheckpointError as error:
            fail(f"cannot resume: {error}")
    epoch = jax.jit(jax.vmap(trainer.epoch), donate_argnums=0)
    keep_best = jax.jit(jax.vmap(trainer.keep_best))
    grid = jax.jit(jax.vmap(lambda p, k: trainer.task_grid(p, k, eval_env, EVAL_SIGMAS, args.eval_episodes),
                            in_axes=(0, None)))

    steps_per_epoch = args.num_envs * args.steps_per_epoch
    num_epochs = math.ceil(args.total_steps / steps_per_epoch)
    done_epochs = int(np.asarray(state.env_steps)[0]) // steps_per_epoch
    meta = dict(package_version=uavland_jax.__version__, args=_jsonable(dataclasses.asdict(args)),
                ddpg=dataclasses.asdict(trainer.config), kalman=dataclasses.asdict(trainer.policy.kalman),
                env=_jsonable(dataclasses.asdict(trainer.env.params)))
    if done_epochs >= num_epochs:
        print(f"{run_dir} is already complete ({done_epochs * steps_per_epoch} env steps)")
        return 0
    log = RunLog(run_dir)
    time_to_95 = None
    last = {}
    best = saved_meta.get("best") or [dict(score=-1.0, env_steps=0) for _ in range(args.num_seeds)]

    def checkpoint(epoch_index):
        env_steps = epoch_index * steps_per_epoch
        return save(checkpoints, env_steps, state, dict(meta, env_steps=env_steps, eval=last.get("eval"), best=best))

    with progress_bar(num_epochs * steps_per_epoch, done_epochs * steps_per_epoch) as bar:
        for epoch_index in range(done_epochs + 1, num_epochs + 1):
            tick = time.perf_counter()
            state, stats = epoch(state)
            stats = jax.device_get(stats)
            seconds = time.perf_counter() - tick
            if not all(np.isfinite(stats[k]).all() for k in ("critic_loss", "actor_loss", "q")):
                bar.stop()
                print(f"error: non-finite loss at {epoch_index * steps_per_epoch} env steps; stopped, "
                      f"the last good checkpoint is kept in {checkpoints}", file=sys.stderr)
                return 1
            episodes = np.maximum(stats["episodes"], 1)
            record = dict(
                env_steps=epoch_index * steps_per_epoch, wall_s=time.perf_counter() - wall_start,
                steps_per_s=args.num_seeds * steps_per_epoch / seconds,
                episode_return=float((stats["return_sum"] / episodes).mean()),
                train_landing=float((stats["landed"] / episodes).mean()),
                critic_loss=float(stats["critic_loss"].mean()), actor_loss=float(stats["actor_loss"].mean()),
                q=float(stats["q"].mean()))
            final = epoch_index == num_epochs or (
                args.time_budget is not None and time.perf_counter() - wall_start > args.time_budget)
            if epoch_index % args.eval_every == 0 or final:
                scores = np.asarray(grid(state.actor_params, jax.random.PRNGKey(epoch_index)))  # (seeds, 2, T, S)
                landing = scores[:, LANDING]
                score = scores.mean(axis=(1, 2, 3))  # landing success and TSR, weighed alike
                for seed_index in np.flatnonzero(score > np.asarray(state.best_score)):
                    best[seed_index] = dict(score=float(score[seed_index]), env_steps=record["env_steps"])
                state = keep_best(state, score)
                last["eval"] = _grid_record(scores, trainer.env.trajectory_names)
                record.update(last["eval"])
                if time_to_95 is None and (landing[:, :, 0] >= 0.95).all():
                    time_to_95 = record["wall_s"]
                    record["time_to_95_sigma0_s"] = time_to_95
            log.write(record)
            bar.update(record)
            if epoch_index % args.checkpoint_every == 0 or final:
                path = checkpoint(epoch_index)
            if final:
                break
    log.close()
    print(summary(last.get("eval", {}), trainer.env.trajectory_names, args.num_seeds))
    for seed_index, b in enumerate(best):
        print(f"agent {seed_index}: the checkpoint's policy is its best-evaluated actor, mean landing and TSR "
              f"{100 * b['score']:.1f} % over the grid at {b['env_steps']} env steps")
    if time_to_95 is not None:
        print(f"95 % landing at sigma 0 on every trajectory (in-training evaluation) after {time_to_95:.1f} s")
    print(f"{time.perf_counter() - wall_start:.1f} s in all; final checkpoint: {path}")
    return 0


GRID_METRICS = {LANDING: "landing", TRACKING: "tsr"}  # what task_grid scores in each task


def _grid_record(scores, trajectory_names) -> dict:
    """Per-cell landing success and TSR (%), mean over seeds, and the spread when there are several."""
    record = {}
    for task, metric in GRID_METRICS.items():
        for t, name in enumerate(trajectory_names):
            for s, sigma in enumerate(EVAL_SIGMAS):
                cell = 100 * scores[:, task, t, s]
                record[f"eval/{metric}_{name}_sigma{sigma:g}"] = float(cell.mean())
                if len(cell) > 1:
                    record[f"eval/{metric}_{name}_sigma{sigma:g}_std"] = float(cell.std(ddof=1))
    return record


def summary(evaluation: dict, trajectory_names, num_seeds: int) -> str:
    if not evaluation:
        return ""
    spread = num_seeds > 1
    lines = []
    for metric, title in (("landing", "landing success"), ("tsr", "tracking success rate (TSR, altitude held)")):
        lines += ["", f"{title} (%) of the last actor (greedy), in-training evaluation"
                  + (f", mean ± std over {num_seeds} seeds" if spread else ""),
                  "| trajectory | " + " | ".join(f"sigma {s:g}" for s in EVAL_SIGMAS) + " |",
                  "|---|" + "---:|" * len(EVAL_SIGMAS)]
        for name in trajectory_names:
            cells = []
            for sigma in EVAL_SIGMAS:
                key = f"eval/{metric}_{name}_sigma{sigma:g}"
                cells.append(f"{evaluation[key]:.1f}" + (f" ± {evaluation[key + '_std']:.1f}" if spread else ""))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _jsonable(d: dict) -> dict:
    return json.loads(json.dumps(d, default=str))


if __name__ == "__main__":
    sys.exit(main())
