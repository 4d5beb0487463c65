"""Checkpoints: the whole training state (orbax, written atomically: a temporary folder renamed
when complete) beside a JSON record of the configuration and the package version."""

from __future__ import annotations

import logging
from pathlib import Path

import orbax.checkpoint as ocp

logging.getLogger("absl").setLevel(logging.ERROR)  # orbax logs every save at INFO


class CheckpointError(Exception):
    """A checkpoint folder that cannot be read back."""


def _manager(directory: Path, max_to_keep: int | None = 2) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep, enable_async_checkpointing=False, create=True)
    return ocp.CheckpointManager(Path(directory).absolute(), options=options)


def save(directory: Path, step: int, state, meta: dict) -> Path:
    """Writes `state` (a pytree) and `meta` (JSON-able) as checkpoint `step`; keeps the last two."""
    with _manager(directory) as manager:
        manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)))
        manager.wait_until_finished()
    return Path(directory).absolute() / str(step)


def latest_step(directory: Path) -> int | None:
    if not Path(directory).is_dir():
        return None
    with _manager(directory, None) as manager:
        return manager.latest_step()


def load_meta(directory: Path, step: int | None = None) -> tuple[int, dict]:
    """(step, meta) of checkpoint `step`, the latest by default."""
    directory = Path(directory)
    try:
        step = latest_step(directory) if step is None else step
        if step is None:
            raise CheckpointError(f"no checkpoint in {directory}")
        with _manager(directory, None) as manager:
            meta = manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
    except CheckpointError:
        raise
    except Exception as error:  # orbax raises many kinds; the user needs one line
        raise CheckpointError(f"cannot read the checkpoint in {directory}: {type(error).__name__}: {error}") from None
    return step, meta


def load_state(directory: Path, step: int, abstract_state):
    """The state of checkpoint `step`, shaped like `abstract_state` (e.g. from jax.eval_shape)."""
    try:
        with _manager(directory, None) as manager:
            restored = manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract_state)))
    except Exception as error:
        raise CheckpointError(f"cannot read the checkpoint in {directory}: {type(error).__name__}: {error}") from None
    return restored["state"]
