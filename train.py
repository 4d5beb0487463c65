"""Train a tracking-and-landing policy (default: --algo ddpg-vehicles): python train.py --num-envs 256

The flags are uavland_jax.training.TrainArgs's fields, the loop uavland_jax.training.fit; this script
joins the run's processes, locks the run folder, shows progress, logs (TensorBoard, metrics.jsonl) and
writes checkpoints. `--resume` continues the run in --run-dir from its last checkpoint."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import time

from uavland_jax import distributed, supervisor
from uavland_jax.agents.registry import DEFAULT_ALGO
from uavland_jax.checks import require, require_memory, require_room
from uavland_jax.cli import fail, parse
from uavland_jax.env import UAVLanding
from uavland_jax.training import checkpoint, loop, resume
from uavland_jax.training.lock import RunFolderLocked, RunLock
from uavland_jax.training.log import RunLog, Silent, progress_bar
from uavland_jax.training.settings import TrainArgs, abstract_state, build, check_brax, jsonable, run_meta


def parse_args(argv=None) -> TrainArgs:
    """TrainArgs from the command line, with the chosen --algo's defaults."""
    early = argparse.ArgumentParser(add_help=False)
    early.add_argument("--algo", default=DEFAULT_ALGO)
    known, _ = early.parse_known_args(argv)
    try:
        default = TrainArgs.defaults(known.algo)
    except ValueError:  # an unknown --algo: tyro names the choices
        default = TrainArgs()
    return parse(TrainArgs, argv, prog="train.py", default=default)


def main(argv=None) -> int:
    args = parse_args(argv)
    p = args.processes
    try:
        processes = distributed.settings(p.coordinator, p.num_processes, p.process_id, p.peer_timeout_s)
        if processes[1] > 1 and not supervisor.is_worker():  # the work runs in a child that cannot end natively
            return supervisor.supervise([__file__, *(sys.argv[1:] if argv is None else argv)], processes,
                                        p.peer_timeout_s)
        supervisor.become_worker()
        distributed.initialize(*processes, timeout_s=p.peer_timeout_s)
    except ValueError as error:
        fail(str(error))
    supervisor.joined()
    try:
        return run(args)
    except SystemExit:
        distributed.stop_before_start()  # a process that stops before training stops the others too
        raise
    except Exception as error:
        if not supervisor.is_worker():
            raise
        # A peer lost mid-run fails this process's next collective: it stops at once, and so do the others.
        supervisor.stop(error, processes[2], loop.kept(args.run_dir / "checkpoints", loop.SAVE_FAILED))


def run(args: TrainArgs) -> int:
    run_dir, primary = args.run_dir, distributed.is_primary()
    if primary and run_dir.exists() and not run_dir.is_dir():
        fail(f"--run-dir {run_dir} is a file, not a folder")
    if args.resume:
        return resume_run(args) if primary else resume_elsewhere(args)
    try:
        require(args.family != "brax" or not distributed.multi_process(),
                f"--algo {args.algo} runs Brax's own loop, in one process")
        if args.family == "brax":
            check_brax(args)
            trainer = eval_env = None
        else:
            trainer, eval_env = build(args)  # checks the settings, once
        need = checkpoint.state_bytes(abstract_state(trainer, args.num_seeds)) if trainer is not None else 0
        require_memory(need, f"the run (its replay buffer: --buffer-size {args.replay.buffer_size} x "
                             f"{args.num_seeds} agent(s))")
    except ValueError as error:
        fail(str(error))
    with locked_run_dir(run_dir):
        if primary and checkpoint.latest_step(run_dir / "checkpoints") is not None:
            fail(f"{run_dir} already holds a run; pass --resume to continue it or choose another --run-dir")
        if trainer is None:
            return train_brax(args)
        if primary:
            checked(require_room, run_dir / "checkpoints", 2 * need, f"its checkpoints (two of {need / 1e9:.2f} GB)")
        start(args)
        return train(args, trainer, eval_env)


def start(cli: TrainArgs) -> None:
    """Every process ready, with the same flags (one line and exit 2 on every process otherwise)."""
    # Each process's own (or its variables'): its id, and the others as each was given them.
    same = dataclasses.replace(cli, processes=dataclasses.replace(cli.processes, coordinator=None, num_processes=None,
                                                                  process_id=None))
    error = distributed.agree(True, json.dumps(jsonable(dataclasses.asdict(same))))
    if error:
        fail(error)


def checked(check, *args) -> None:
    """Runs a checks.require_* and turns its ValueError into one error line."""
    try:
        check(*args)
    except ValueError as error:
        fail(str(error))


def resume_run(cli: TrainArgs) -> int:
    """Continues the run in cli.run_dir from its newest checkpoint that verifies (newer damaged
    ones are set aside); the saved settings hold, and other flags than settings.RESUMABLE are refused."""
    run_dir, checkpoints = cli.run_dir, cli.run_dir / "checkpoints"
    if not checkpoints.is_dir():
        fail(f"cannot resume: no checkpoint in {checkpoints}")
    with locked_run_dir(run_dir):
        try:
            args, trainer, state, meta = resume.restore(cli)
        except ValueError as error:
            fail(str(error))
        resume.cut_history(run_dir / "metrics.jsonl", meta["env_steps"])
        start(cli)
        distributed.json_from_primary(meta)
        return train(args, trainer, UAVLanding(trainer.env.params), distributed.from_primary(state), meta)


def resume_elsewhere(cli: TrainArgs) -> int:
    """--resume on a process other than 0: the run's settings and state come from process 0."""
    start(cli)
    meta = distributed.json_from_primary(None)
    args, trainer, template = resume.restore_elsewhere(cli, meta)
    return train(args, trainer, UAVLanding(trainer.env.params), distributed.from_primary(template), meta)


@contextlib.contextmanager
def locked_run_dir(run_dir):
    """The run folder, created and checked writable, locked against other processes for the block
    (on process 0 of a run over several; the others do not touch it)."""
    if not distributed.is_primary():
        yield
        return
    checked(require_room, run_dir / "checkpoints", 0, "the run")
    try:
        with RunLock(run_dir):
            yield
    except RunFolderLocked as error:
        fail(str(error))


def train_brax(args: TrainArgs) -> int:
    """Brax's SAC or PPO (loop.fit_brax); the final policy is saved as a checkpoint eval.py reads."""
    log, began = RunLog(args.run_dir), time.perf_counter()

    def on_eval(record):
        log.write(record)
        landing = " / ".join(f"{v:.0f}" for name, v in record.items() if name.startswith("eval/landing_"))
        print(f"{record['env_steps']} env steps, {record['train_s']:.0f} s: landing (%) {landing}", flush=True)

    state, env_params = loop.fit_brax(args, on_eval)
    log.close()
    path = checkpoint.save(args.run_dir / "checkpoints", args.total_steps, state, run_meta(args, env_params))
    print(f"{time.perf_counter() - began:.1f} s in all; final checkpoint: {path}")
    return 0


def train(args: TrainArgs, trainer, eval_env, state=None, resumed=None) -> int:
    """fit (or, given a checkpoint's state and record, its continuation) with this script's log,
    progress bar and checkpoints; prints the outcome and returns the exit code."""
    run_dir, checkpoints, primary = args.run_dir, args.run_dir / "checkpoints", distributed.is_primary()
    done, (steps_per_epoch, num_epochs) = (resumed or {}).get("env_steps", 0), loop.epochs(trainer, args.total_steps)
    if done >= num_epochs * steps_per_epoch:
        print(f"{run_dir} is already complete ({done} env steps)")
        return 0
    if primary:
        run_dir.mkdir(parents=True, exist_ok=True)
    log = RunLog(run_dir) if primary else Silent()
    shown = progress_bar(num_epochs * steps_per_epoch, done) if primary else contextlib.nullcontext(Silent())
    with shown as bar:
        result = loop.fit(trainer, eval_env, args, state, resumed, save=loop.run_dir_saver(args, trainer),
                         on_record=lambda record, _: log.write(record) or bar.update(record))
    log.close()
    if result.error is not None:
        print(f"error: {result.error}; stopped, {loop.kept(checkpoints, result.stopped)}", file=sys.stderr)
        return 1
    if not primary:
        return 0
    print(loop.report(result, trainer.env.trajectory_names))
    print(f"{result.wall_s:.1f} s in all; final checkpoint: {result.checkpoint}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
