"""The training loop: jitted epochs of a built trainer (its seeds vmapped), the in-training
evaluation, the best actor kept, checkpoints and records handed to callbacks. It returns what
happened (`FitResult`) instead of printing or exiting; train.py shows it.

    trainer, eval_env = build(args)
    result = fit(trainer, eval_env, args)

Every process of a run over several calls it alike (distributed.py): each steps its share of
the envs, and only process 0 calls `save`.
"""

from __future__ import annotations

import math
import time
from typing import Callable, NamedTuple

import jax
import numpy as np

from uavland_jax import distributed
from uavland_jax.agents import brax_peers
from uavland_jax.agents.off_policy import OffPolicyTrainer, TrainState
from uavland_jax.env import UAVLanding
from uavland_jax.training import checkpoint
from uavland_jax.training.keep import EVAL_SIGMAS, RULES, MeanRule
from uavland_jax.training.settings import TrainArgs, run_meta

# Why a fit stopped: the run's planned env steps, its time budget, a callback, or a failure.
FINISHED, TIME_BUDGET, CALLBACK, NON_FINITE, SAVE_FAILED, COMPLETE = (
    "finished", "time budget", "callback", "non-finite loss", "checkpoint failed", "already complete")


class FitResult(NamedTuple):
    state: TrainState  # every seed's, stacked
    stopped: str  # one of the reasons above
    env_steps: int  # per agent, done in all (a resumed run's included)
    evaluation: dict  # the last in-training evaluation's record (keep.py's cells), {} if none ran
    best: list[dict]  # per agent: the kept actor's score (and what it means) and env steps
    time_to_95_sigma0_s: float | None  # wall time until 95 % landing at sigma 0 on every trajectory
    wall_s: float  # wall time over every invocation of the run
    checkpoint: object = None  # what the last `save` returned (process 0)
    error: str | None = None  # why a failed fit stopped, one line


def epochs(trainer: OffPolicyTrainer, total_steps: int) -> tuple[int, int]:
    """(env steps per epoch and agent, epochs to reach `total_steps`)."""
    steps_per_epoch = trainer.num_envs * trainer.steps_per_epoch
    return steps_per_epoch, math.ceil(total_steps / steps_per_epoch)


def fit(trainer: OffPolicyTrainer, eval_env: UAVLanding, args: TrainArgs, state: TrainState | None = None,
        resumed: dict | None = None, *, on_record: Callable | None = None, save: Callable | None = None,
        evaluate: bool = True) -> FitResult:
    """Trains `args.num_seeds` agents from `args.seed` (or continues `state`, whose checkpoint
    record is `resumed`) to `args.total_steps` env steps each, or past `args.time_budget` seconds.
    The trainer sets the envs and the epoch; `args` the loop's steps, evaluation and checkpoints.

    on_record(record, state): after every epoch, with its record (env steps, wall time, losses,
    training episodes' return and landing, and the evaluation's cells when one ran); returning
    True stops the run there (process 0's return counts). save(env_steps, host_state, record):
    writes a checkpoint (every --checkpoint-every epochs, every --checkpoint-every-s seconds and
    where the run stops) of the state and
    the loop's record (env steps, last evaluation, best, wall time, time to 95 %), which a resumed
    fit takes back as `resumed`; an OSError stops the run. `evaluate=False` skips the in-training
    evaluation and keep-best (the callbacks judge the run)."""
    resumed = resumed or {}
    # Wall time accumulates over the invocations of a resumed run; the time budget is this one's.
    started = time.perf_counter()
    wall_start = started - resumed.get("wall_s", 0.0)
    if state is None:  # host keys: every process passes the same to the jit that spans them
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(args.seed), args.num_seeds))
        state = jax.jit(jax.vmap(trainer.init))(keys)
    epoch = jax.jit(jax.vmap(trainer.epoch), donate_argnums=0)
    keep_best = jax.jit(jax.vmap(trainer.keep_best))
    rule = RULES[args.keep](trainer, eval_env, args.eval_episodes) if evaluate else None
    steps_per_epoch, num_epochs = epochs(trainer, args.total_steps)
    done_epochs = int(distributed.to_host(state.runner.env_steps)[0]) // steps_per_epoch
    time_to_95 = resumed.get("time_to_95_sigma0_s")
    best = resumed.get("best") or [dict(score=-1.0, env_steps=0) for _ in range(args.num_seeds)]
    last = dict(saved_at=time.perf_counter(), path=None, eval={})

    def result(stopped: str, epoch_index: int, error: str | None = None) -> FitResult:
        return FitResult(state, stopped, epoch_index * steps_per_epoch, last["eval"], best, time_to_95,
                         time.perf_counter() - wall_start, last["path"], error)

    def checkpoint(env_steps: int) -> str | None:
        """Hands the state to `save` (process 0; every process calls this); why not, if it failed."""
        record = dict(env_steps=env_steps, eval=last["eval"] or None, best=best,
                      wall_s=time.perf_counter() - wall_start, time_to_95_sigma0_s=time_to_95)
        host_state, error = distributed.to_host(state), None
        if distributed.is_primary():
            try:
                last["path"] = save(env_steps, host_state, record)
            except OSError as e:  # e.g. the disk filled up during the run
                error = e.strerror or str(e)
        last["saved_at"] = time.perf_counter()
        if distributed.decide(error is not None):
            return error or "process 0 could not write it"
        return None

    if done_epochs >= num_epochs:
        return result(COMPLETE, done_epochs)
    for epoch_index in range(done_epochs + 1, num_epochs + 1):
        env_steps = epoch_index * steps_per_epoch
        tick = time.perf_counter()
        state, stats = epoch(state)
        stats = distributed.to_host(stats)
        seconds = time.perf_counter() - tick
        if not all(np.isfinite(stats[k]).all() for k in trainer.agent.loss_names):
            return result(NON_FINITE, epoch_index, f"non-finite loss at {env_steps} env steps")
        episodes = np.maximum(stats["episodes"], 1)
        record = dict(
            env_steps=env_steps, wall_s=time.perf_counter() - wall_start,
            steps_per_s=args.num_seeds * steps_per_epoch / seconds,
            episode_return=float((stats["return_sum"] / episodes).mean()),
            train_landing=float((stats["landed"] / episodes).mean()),
            **{k: float(stats[k].mean()) for k in trainer.agent.loss_names})
        out_of_time = distributed.decide(args.time_budget is not None
                                         and time.perf_counter() - started > args.time_budget)
        final = epoch_index == num_epochs or out_of_time
        if evaluate and (epoch_index % args.eval_every == 0 or final):
            scores = rule.evaluate(trainer.policy_params(state), epoch_index)
            score = rule.score(scores)
            for seed_index in np.flatnonzero(score > distributed.to_host(state.best.score)):
                best[seed_index] = dict(score=float(score[seed_index]), env_steps=env_steps,
                                        kept_for=rule.describe(float(score[seed_index])))
            state = keep_best(state, score)
            last["eval"] = rule.record(scores)
            record.update(last["eval"])
            if time_to_95 is None and (rule.sigma0_landing(scores) >= 0.95).all():
                time_to_95 = record["time_to_95_sigma0_s"] = record["wall_s"]
        stop = distributed.decide(on_record is not None and bool(on_record(record, state)))  # process 0's word
        due = distributed.decide(time.perf_counter() - last["saved_at"] >= args.checkpoint_every_s)
        if save is not None and (epoch_index % args.checkpoint_every == 0 or due or final or stop):
            error = checkpoint(env_steps)
            if error is not None:
                return result(SAVE_FAILED, epoch_index, f"cannot write the checkpoint at {env_steps} env steps "
                                                        f"({error})")
        if final or stop:
            return result(FINISHED if epoch_index == num_epochs else TIME_BUDGET if final else CALLBACK, epoch_index)
    raise AssertionError("unreachable: the last epoch is final")


def run_dir_saver(args: TrainArgs, trainer: OffPolicyTrainer) -> Callable:
    """fit's `save` for train.py's run folder: checkpoints in args.run_dir/checkpoints, each with
    the run's settings (run_meta) beside the loop's record, so load_policy and --resume read them."""
    meta = run_meta(args, trainer.env.params)
    return lambda env_steps, host_state, record: checkpoint.save(args.run_dir / "checkpoints", env_steps, host_state,
                                                                 dict(meta, **record))


def kept(checkpoints, stopped: str) -> str:
    """Where a stopped run can be continued from (on process 0; the others point to it)."""
    if not distributed.is_primary():
        return "see process 0"
    step, _ = checkpoint.newest_intact(checkpoints)
    if step is None:
        return "no checkpoint was written yet"
    return f"the last good checkpoint is {checkpoints / str(step)}" + (
        "; --resume continues from it" if stopped == SAVE_FAILED else "")


def report(result: FitResult, trajectory_names) -> str:
    """What a finished fit shows: the last evaluation's tables, each agent's kept actor and the
    time to 95 % landing at sigma 0."""
    lines = [summary(result.evaluation, trajectory_names, len(result.best))]
    lines += [f"agent {i}: the checkpoint's policy is its best-evaluated actor, "
              f"{b.get('kept_for') or MeanRule.describe(b['score'])} at {b['env_steps']} env steps"
              for i, b in enumerate(result.best)]
    if result.time_to_95_sigma0_s is not None:
        lines.append(f"95 % landing at sigma 0 on every trajectory (in-training evaluation) after "
                     f"{result.time_to_95_sigma0_s:.1f} s")
    return "\n".join(lines)


def summary(evaluation: dict, trajectory_names, num_seeds: int) -> str:
    """The last evaluation's landing and TSR tables (markdown), '' if none ran."""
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


def fit_brax(args: TrainArgs, on_eval: Callable[[dict], None]) -> tuple[dict, object]:
    """Brax's SAC or PPO in Brax's own loop, unchanged (agents/brax_peers.py), on the run's env mix,
    on raw readings or on our filter's estimate (the --algo's perception). on_eval(record) at each
    of Brax's greedy evaluations on the training mix: env steps, wall and training seconds, landing
    (%) per trajectory. Returns (the final policy as a checkpoint's state, the env params it trained on)."""
    env, began = UAVLanding(brax_peers.env_params(args.algo, args.env.params())), time.perf_counter()

    def on_brax_eval(record):
        on_eval(dict(env_steps=record["step"], wall_s=time.perf_counter() - began, train_s=record["train_s"],
                     **{f"eval/landing_{t}": 100 * v for t, v in record["landing"].items()}))

    num_evals = max(2, min(50, args.total_steps // 100_000))
    progress = brax_peers.timed_progress(env.trajectory_names, float("inf"), float("inf"), on_brax_eval)
    overrides = {} if args.num_envs == TrainArgs.num_envs else dict(num_envs=args.num_envs)  # else Brax's settings'
    _, params, _ = brax_peers.train(args.algo, env, args.total_steps, num_evals, seed=args.seed, num_eval_envs=256,
                                    progress=progress, kalman=args.kalman.config(), **overrides)
    return brax_peers.policy_state(params), env.params
