"""Train a tracking-and-landing policy (default: the paper's hybrid DDPG): python train.py --num-envs 256

One jitted epoch (a lax.scan over vectorised env steps, replay writes and updates) at a time;
between epochs this loop shows progress, logs to TensorBoard and metrics.jsonl in the run
folder, evaluates landing success and writes checkpoints. `--num-seeds K` trains K agents in
one vmapped jit. `--resume` continues the run in --run-dir from its last checkpoint. The flags
are the fields of uavland_jax.training.TrainArgs.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import jax
import numpy as np

from uavland_jax import distributed
from uavland_jax.agents import brax_peers
from uavland_jax.agents.off_policy import OffPolicyTrainer
from uavland_jax.checkpoint import (
    CheckpointError,
    latest_step,
    load_meta,
    newest_intact,
    save,
    set_aside,
    state_bytes,
    steps,
)
from uavland_jax.checks import require, require_memory, require_room
from uavland_jax.cli import fail, parse
from uavland_jax.env import UAVLanding
from uavland_jax.env.params import LANDING, TRACKING
from uavland_jax.env.trajectories import trajectory_module_name
from uavland_jax.evaluation.protocols import task_grid
from uavland_jax.run_lock import RunFolderLocked, RunLock
from uavland_jax.run_log import RunLog, Silent, progress_bar
from uavland_jax.runs import restore_training
from uavland_jax.training import TrainArgs, abstract_state, args_from_meta, build, jsonable, run_meta

EVAL_SIGMAS = (0.0, 1.0, 2.0, 4.0)


def parse_args(argv=None) -> TrainArgs:
    """TrainArgs from the command line, with the chosen --algo's (and --faithful's) defaults."""
    early = argparse.ArgumentParser(add_help=False)
    early.add_argument("--algo", default="ddpg")
    early.add_argument("--faithful", action="store_true")
    known, _ = early.parse_known_args(argv)
    try:
        default = TrainArgs.defaults(known.algo, known.faithful)
    except ValueError:  # an unknown --algo: tyro names the choices
        default = TrainArgs()
    args = parse(TrainArgs, argv, prog="train.py", default=default)
    # Files are recorded by absolute path, so eval.py and --resume find them from any folder.
    return dataclasses.replace(args, trajectory_module=tuple(map(trajectory_module_name, args.trajectory_module)))


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        distributed.initialize(*distributed.settings(args.coordinator, args.num_processes, args.process_id))
    except ValueError as error:
        fail(str(error))
    except Exception as error:  # jax.distributed's own (an unreachable coordinator, a timeout)
        fail(f"cannot join the run's other processes: {str(error).strip().splitlines()[0]}")
    try:
        return run(args)
    except SystemExit:
        distributed.stop_before_start()  # a process that stops before training stops the others too
        raise


def run(args: TrainArgs) -> int:
    run_dir, primary = args.run_dir, distributed.is_primary()
    if primary and run_dir.exists() and not run_dir.is_dir():
        fail(f"--run-dir {run_dir} is a file, not a folder")
    if args.resume:
        return resume(args) if primary else resume_elsewhere(args)
    try:
        args.validate()
        args.env_params()  # the trajectory exists (a user's module is imported here)
        require(args.family != "brax" or not distributed.multi_process(),
                f"--algo {args.algo} runs Brax's own loop, in one process")
        trainer, eval_env = build(args) if args.family != "brax" else (None, None)
    except ValueError as error:
        fail(str(error))
    if trainer is not None:
        need = state_bytes(abstract_state(trainer, args.num_seeds))
        checked(require_memory, need, f"the run (its replay buffer: --buffer-size {args.replay.buffer_size} x "
                                      f"{args.num_seeds} agent(s))")
    with locked_run_dir(run_dir):
        if primary and latest_step(run_dir / "checkpoints") is not None:
            fail(f"{run_dir} already holds a run; pass --resume to continue it or choose another --run-dir")
        if trainer is None:
            return train_brax(args)
        if primary:
            checked(require_room, run_dir / "checkpoints", 2 * need, f"its checkpoints (two of {need / 1e9:.2f} GB)")
        start(args)
        return train(args, trainer, eval_env)


def start(cli: TrainArgs) -> None:
    """Every process ready, with the same flags (one line and exit 2 on every process otherwise)."""
    same = dataclasses.replace(cli, coordinator=None, num_processes=None, process_id=None)  # flags or variables
    error = distributed.agree(True, json.dumps(jsonable(dataclasses.asdict(same))))
    if error:
        fail(error)


def checked(check, *args) -> None:
    """Runs a checks.require_* and turns its ValueError into one error line."""
    try:
        check(*args)
    except ValueError as error:
        fail(str(error))


def resume(cli: TrainArgs) -> int:
    """Continues the run in cli.run_dir from its newest checkpoint that verifies (newer damaged
    ones are set aside); the saved settings hold, and other flags than the time budget and the
    devices are refused."""
    run_dir, checkpoints = cli.run_dir, cli.run_dir / "checkpoints"
    if not checkpoints.is_dir():
        fail(f"cannot resume: no checkpoint in {checkpoints}")
    with locked_run_dir(run_dir):
        try:
            step, meta = load_meta(checkpoints)
            saved = args_from_meta(meta)
        except (CheckpointError, ValueError) as error:
            fail(f"cannot resume: {error}")
        changed = changed_flags(cli, saved)
        if changed:
            fail(f"--resume continues {run_dir} with its saved settings; these flags differ from them: "
                 f"{', '.join(changed)} (only --time-budget, --devices and the processes may change)")
        for newer in (s for s in steps(checkpoints) if s > step):  # damaged: out of the way of new saves
            print(f"warning: set aside checkpoint {newer} as {set_aside(checkpoints, newer).name}", file=sys.stderr)
        args = invocation(saved, cli)
        try:
            trainer, state = restore_training(checkpoints, step, args)
        except CheckpointError as error:
            fail(f"cannot resume: {error}")
        need = state_bytes(state)
        checked(require_room, checkpoints, 2 * need, f"its checkpoints (two of {need / 1e9:.2f} GB)")
        cut_history(run_dir / "metrics.jsonl", step)
        start(cli)
        distributed.json_from_primary(meta)
        state = distributed.from_primary(state)
        return train(args, trainer, UAVLanding(trainer.env.params), state, meta)


def resume_elsewhere(cli: TrainArgs) -> int:
    """--resume on a process other than 0: the run's settings and state come from process 0."""
    start(cli)
    meta = distributed.json_from_primary(None)
    args = invocation(args_from_meta(meta), cli)
    trainer, _ = build(args)
    template = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), abstract_state(trainer, args.num_seeds))
    state = distributed.from_primary(template)
    return train(args, trainer, UAVLanding(trainer.env.params), state, meta)


# What a --resume invocation may set: where the run is, this invocation's time, devices and processes.
RESUMABLE = {"run_dir", "resume", "time_budget", "devices", "coordinator", "num_processes", "process_id"}


def invocation(saved: TrainArgs, cli: TrainArgs) -> TrainArgs:
    """The saved run's settings with this invocation's (RESUMABLE) ones."""
    return dataclasses.replace(saved, **{name: getattr(cli, name) for name in RESUMABLE - {"resume"}})


def changed_flags(cli: TrainArgs, saved: TrainArgs) -> list[str]:
    """The flags given on the command line (off their defaults) whose values differ from the saved run's."""
    defaults = TrainArgs.defaults(cli.algo, cli.faithful)
    changed = []
    for field in dataclasses.fields(TrainArgs):
        if field.name in RESUMABLE:
            continue
        given, default, kept = (getattr(a, field.name) for a in (cli, defaults, saved))
        if dataclasses.is_dataclass(given):
            prefix = "" if field.name == "replay" else f"{field.name}."
            changed += [f"--{prefix}{f.name.replace('_', '-')}" for f in dataclasses.fields(given)
                        if getattr(given, f.name) != getattr(default, f.name)
                        and getattr(given, f.name) != getattr(kept, f.name)]
        elif given != default and given != kept:
            changed.append(f"--{field.name.replace('_', '-')}")
    return changed


def cut_history(metrics: Path, env_steps: int) -> None:
    """Drops the records written after the checkpoint a run resumes from (they are trained again)."""
    if not metrics.is_file():
        return
    kept = [line for line in metrics.read_text().splitlines() if json.loads(line)["env_steps"] <= env_steps]
    tmp = metrics.with_name(metrics.name + ".tmp")
    tmp.write_text("".join(line + "\n" for line in kept))
    tmp.replace(metrics)


@contextlib.contextmanager
def locked_run_dir(run_dir: Path):
    """The run folder, created and checked writable, locked against other processes for the block
    (on process 0 of a run over several; the others do not touch it)."""
    if not distributed.is_primary():
        yield
        return
    checked(require_room, run_dir / "checkpoints", 0, "the run")
    try:
        lock = RunLock(run_dir).__enter__()
    except RunFolderLocked as error:
        fail(str(error))
    try:
        yield
    finally:
        lock.__exit__()


def train_brax(args: TrainArgs) -> int:
    """Brax's SAC or PPO, unchanged (agents/brax_peers.py), on the same env mix, on raw readings or
    on our filter's estimate (the --algo's perception); the final policy
    is saved as a checkpoint that eval.py reads like any other run."""
    if args.num_seeds != 1 or args.time_budget is not None:
        fail(f"--algo {args.algo} runs Brax's own loop: no --num-seeds or --time-budget")
    env = UAVLanding(brax_peers.env_params(args.algo, args.env_params()))
    log, start = RunLog(args.run_dir), time.perf_counter()

    def on_eval(record):  # Brax's evaluator, greedy, on the training mix
        landing = {f"eval/landing_{t}": 100 * v for t, v in record["landing"].items()}
        log.write(dict(env_steps=record["step"], wall_s=time.perf_counter() - start, train_s=record["train_s"],
                       **landing))
        print(f"{record['step']} env steps, {record['train_s']:.0f} s: landing (%) "
              + " / ".join(f"{v:.0f}" for v in landing.values()), flush=True)

    num_evals = max(2, min(50, args.total_steps // 100_000))
    progress = brax_peers.timed_progress(env.trajectory_names, float("inf"), float("inf"), on_eval)
    overrides = {} if args.num_envs == TrainArgs.num_envs else dict(num_envs=args.num_envs)  # else Brax's settings'
    _, params, _ = brax_peers.train(args.algo, env, args.total_steps, num_evals, seed=args.seed, num_eval_envs=256,
                                    progress=progress, kalman=args.kalman(), **overrides)
    log.close()
    path = save(args.run_dir / "checkpoints", args.total_steps, brax_peers.policy_state(params),
                run_meta(args, env.params))
    print(f"{time.perf_counter() - start:.1f} s in all; final checkpoint: {path}")
    return 0


def train(args: TrainArgs, trainer: OffPolicyTrainer, eval_env: UAVLanding, state=None, saved_meta=None) -> int:
    """Runs (or, given a checkpoint's state and meta, continues) a training run; returns the exit code."""
    saved_meta = saved_meta or {}
    # Wall time accumulates over the invocations of a resumed run; the time budget is this one's.
    started = time.perf_counter()
    wall_start = started - saved_meta.get("wall_s", 0.0)
    run_dir, checkpoints = args.run_dir, args.run_dir / "checkpoints"
    primary = distributed.is_primary()  # the process that shows, logs and writes checkpoints
    if primary:
        run_dir.mkdir(parents=True, exist_ok=True)
    if state is None:  # host keys: every process passes the same to the jit that spans them
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(args.seed), args.num_seeds))
        state = jax.jit(jax.vmap(trainer.init))(keys)
    epoch = jax.jit(jax.vmap(trainer.epoch), donate_argnums=0)
    keep_best = jax.jit(jax.vmap(trainer.keep_best))
    grid = jax.jit(jax.vmap(lambda p, k: task_grid(eval_env, trainer.controller(p, eval_env), k, EVAL_SIGMAS,
                                                   args.eval_episodes, mesh=trainer.mesh), in_axes=(0, None)))

    steps_per_epoch = args.num_envs * args.steps_per_epoch
    num_epochs = math.ceil(args.total_steps / steps_per_epoch)
    done_epochs = int(distributed.to_host(state.runner.env_steps)[0]) // steps_per_epoch
    meta = run_meta(args, trainer.env.params)
    if done_epochs >= num_epochs:
        print(f"{run_dir} is already complete ({done_epochs * steps_per_epoch} env steps)")
        return 0
    log = RunLog(run_dir) if primary else Silent()
    time_to_95 = saved_meta.get("time_to_95_sigma0_s")
    last = {"saved_at": time.perf_counter(), "path": None}
    best = saved_meta.get("best") or [dict(score=-1.0, env_steps=0) for _ in range(args.num_seeds)]

    def checkpoint(epoch_index) -> str | None:
        """Writes the state (process 0; every process calls it); why not, on every process, if it failed."""
        env_steps = epoch_index * steps_per_epoch
        record = dict(meta, env_steps=env_steps, eval=last.get("eval"), best=best,
                      wall_s=time.perf_counter() - wall_start, time_to_95_sigma0_s=time_to_95)
        host_state, error = distributed.to_host(state), None
        if primary:
            try:
                last["path"] = save(checkpoints, env_steps, host_state, record)
            except OSError as e:  # e.g. the disk filled up during the run
                error = e.strerror or str(e)
        last["saved_at"] = time.perf_counter()
        if distributed.decide(error is not None):
            return error or "process 0 could not write it"
        return None

    def kept() -> str:
        if not primary:
            return "process 0 names the last good checkpoint"
        step, _ = newest_intact(checkpoints)
        return f"the last good checkpoint is {checkpoints / str(step)}" if step is not None else \
            "no checkpoint was written yet"

    shown = progress_bar(num_epochs * steps_per_epoch, done_epochs * steps_per_epoch) if primary else \
        contextlib.nullcontext(Silent())
    with shown as bar:
        for epoch_index in range(done_epochs + 1, num_epochs + 1):
            tick = time.perf_counter()
            state, stats = epoch(state)
            stats = distributed.to_host(stats)
            seconds = time.perf_counter() - tick
            if not all(np.isfinite(stats[k]).all() for k in trainer.agent.loss_names):
                bar.stop()
                print(f"error: non-finite loss at {epoch_index * steps_per_epoch} env steps; stopped, {kept()}",
                      file=sys.stderr)
                return 1
            episodes = np.maximum(stats["episodes"], 1)
            record = dict(
                env_steps=epoch_index * steps_per_epoch, wall_s=time.perf_counter() - wall_start,
                steps_per_s=args.num_seeds * steps_per_epoch / seconds,
                episode_return=float((stats["return_sum"] / episodes).mean()),
                train_landing=float((stats["landed"] / episodes).mean()),
                **{k: float(stats[k].mean()) for k in trainer.agent.loss_names})
            final = epoch_index == num_epochs or distributed.decide(
                args.time_budget is not None and time.perf_counter() - started > args.time_budget)
            if epoch_index % args.eval_every == 0 or final:
                # (seeds, tasks, trajectories, sigmas)
                scores = distributed.to_host(grid(trainer.policy_params(state), jax.random.PRNGKey(epoch_index)))
                landing = scores[:, LANDING]
                score = scores.mean(axis=(1, 2, 3))  # landing success and TSR, weighed alike
                for seed_index in np.flatnonzero(score > distributed.to_host(state.best.score)):
                    best[seed_index] = dict(score=float(score[seed_index]), env_steps=record["env_steps"])
                state = keep_best(state, score)
                last["eval"] = _grid_record(scores, trainer.env.trajectory_names)
                record.update(last["eval"])
                if time_to_95 is None and (landing[:, :, 0] >= 0.95).all():
                    time_to_95 = record["wall_s"]
                    record["time_to_95_sigma0_s"] = time_to_95
            log.write(record)
            bar.update(record)
            due = distributed.decide(time.perf_counter() - last["saved_at"] >= args.checkpoint_every_s)
            if epoch_index % args.checkpoint_every == 0 or due or final:
                error = checkpoint(epoch_index)
                if error is not None:
                    bar.stop()
                    where = f"{kept()}; --resume continues from it" if primary else "see process 0"
                    print(f"error: cannot write the checkpoint at {epoch_index * steps_per_epoch} env steps "
                          f"({error}); stopped, {where}", file=sys.stderr)
                    return 1
            if final:
                break
    log.close()
    if not primary:
        return 0
    print(summary(last.get("eval", {}), trainer.env.trajectory_names, args.num_seeds))
    for seed_index, b in enumerate(best):
        print(f"agent {seed_index}: the checkpoint's policy is its best-evaluated actor, mean landing and TSR "
              f"{100 * b['score']:.1f} % over the grid at {b['env_steps']} env steps")
    if time_to_95 is not None:
        print(f"95 % landing at sigma 0 on every trajectory (in-training evaluation) after {time_to_95:.1f} s")
    print(f"{time.perf_counter() - wall_start:.1f} s in all; final checkpoint: {last['path']}")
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


if __name__ == "__main__":
    sys.exit(main())
