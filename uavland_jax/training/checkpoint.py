"""Checkpoints: the whole training state (orbax, written atomically: a temporary folder renamed
when complete) beside a JSON record of the configuration and the package version, and a
SHA-256 digest of every file, written last. A checkpoint is used only if its files match their
digest; asked for the latest, the loaders take the newest checkpoint that verifies and say, in
one line each, which newer ones they skipped and why."""

from __future__ import annotations

import hashlib
import json
import logging
import sys
from pathlib import Path

import jax
import orbax.checkpoint as ocp

from uavland_jax.checks import first_line
from uavland_jax.files import write_atomically

logging.getLogger("absl").setLevel(logging.ERROR)  # orbax logs every save at INFO

DIGEST = "digest.json"


class CheckpointError(Exception):
    """A checkpoint folder that cannot be read back."""


def _manager(directory: Path, max_to_keep: int | None = 2) -> ocp.CheckpointManager:
    directory = Path(directory).absolute()
    options = dict(max_to_keep=max_to_keep, enable_async_checkpointing=False, create=True)
    if jax.process_count() > 1:
        # This process alone reads and writes (process 0 writes the whole state, gathered:
        # distributed.py); orbax would otherwise wait for the others.
        directory.mkdir(parents=True, exist_ok=True)
        options.update(create=False, multiprocessing_options=ocp.options.MultiprocessingOptions(
            primary_host=jax.process_index(), active_processes={jax.process_index()}))
    return ocp.CheckpointManager(directory, options=ocp.CheckpointManagerOptions(**options))


def _file_digests(folder: Path) -> dict[str, str]:
    digests = {}
    for path in sorted(p for p in folder.rglob("*") if p.is_file() and p.name != DIGEST):
        digests[path.relative_to(folder).as_posix()] = hashlib.sha256(path.read_bytes()).hexdigest()
    return digests


def save(directory: Path, step: int, state, meta: dict) -> Path:
    """Writes `state` (a pytree) and `meta` (JSON-able) as checkpoint `step`, then its digest;
    keeps the last two. OSError (e.g. a full disk) leaves the earlier checkpoints intact."""
    with _manager(directory) as manager:
        manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)))
        manager.wait_until_finished()
    folder = Path(directory).absolute() / str(step)
    seal(folder)
    return folder


def seal(folder: Path) -> None:
    """Writes the digest of every file of a finished checkpoint folder (atomically, last)."""
    write_atomically(Path(folder) / DIGEST, json.dumps(_file_digests(Path(folder))))


def verify(directory: Path, step: int) -> None:
    """CheckpointError unless every file of checkpoint `step` matches its digest."""
    folder = Path(directory) / str(step)
    try:
        expected = json.loads((folder / DIGEST).read_text())
        if not isinstance(expected, dict):
            raise ValueError("not a table of files")
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {folder} has no digest (its save did not finish, or an older version "
                              "wrote it)") from None
    except (OSError, ValueError) as error:
        raise CheckpointError(f"checkpoint {folder} has an unreadable digest ({error})") from None
    try:
        found = _file_digests(folder)
    except OSError as error:
        raise CheckpointError(f"checkpoint {folder} cannot be read ({error})") from None
    for name in sorted(set(expected) | set(found)):
        if name not in found:
            raise CheckpointError(f"checkpoint {folder} is damaged: {name} is missing")
        if expected.get(name) != found[name]:
            raise CheckpointError(f"checkpoint {folder} is damaged: {name} does not match its digest")


def steps(directory: Path) -> list[int]:
    """The checkpoint steps in `directory`, newest first (verified or not)."""
    if not Path(directory).is_dir():
        return []
    return sorted((int(p.name) for p in Path(directory).iterdir() if p.is_dir() and p.name.isdigit()), reverse=True)


def latest_step(directory: Path) -> int | None:
    """The newest checkpoint step in `directory`, verified or not (None if there is none)."""
    found = steps(directory)
    return found[0] if found else None


def newest_intact(directory: Path) -> tuple[int | None, list[CheckpointError]]:
    """(the newest checkpoint step that verifies or None, why each newer one did not)."""
    skipped = []
    for step in steps(directory):
        try:
            verify(directory, step)
            return step, skipped
        except CheckpointError as error:
            skipped.append(error)
    return None, skipped


def latest_verified_step(directory: Path) -> int:
    """The newest checkpoint that verifies; each newer one skipped is named on stderr, one line each."""
    step, skipped = newest_intact(directory)
    if step is None:
        if not skipped:
            raise CheckpointError(f"no checkpoint in {directory}")
        raise CheckpointError(f"no checkpoint in {directory} verifies ({len(skipped)} found; the newest: {skipped[0]})")
    for error in skipped:
        print(f"warning: skipped {error}", file=sys.stderr)
    return step


def set_aside(directory: Path, step: int) -> Path:
    """Renames a damaged checkpoint out of the way (kept for inspection, never loaded), so that a
    resumed run can write that step again."""
    folder = Path(directory) / str(step)
    target = folder.with_name(f"damaged-{step}")
    n = 1
    while target.exists():
        target, n = folder.with_name(f"damaged-{step}-{n}"), n + 1
    folder.rename(target)
    return target


def verified_step(directory: Path, step: int | None = None) -> int:
    """`step` once its files verify, or (None) the newest checkpoint that verifies."""
    if step is None:
        return latest_verified_step(directory)
    verify(directory, step)
    return step


def load_meta(directory: Path, step: int | None = None) -> tuple[int, dict]:
    """(step, meta) of checkpoint `step` (verified), or of the newest one that verifies."""
    step = verified_step(Path(directory), step)
    return step, read_meta(directory, step)


def read_meta(directory: Path, step: int) -> dict:
    """The meta of checkpoint `step`, already verified (load_meta verifies and reads)."""
    try:
        with _manager(directory, None) as manager:
            meta = manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
    except Exception as error:  # orbax raises many kinds; the user needs one line
        raise CheckpointError(f"cannot read the checkpoint in {directory}: {first_line(error)}") from None
    return meta


def load_state(directory: Path, step: int, abstract_state):
    """The state of checkpoint `step`, shaped like `abstract_state` (e.g. from jax.eval_shape). Read its
    meta with load_meta first: that verifies the checkpoint's files."""
    try:
        with _manager(directory, None) as manager:
            restored = manager.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract_state)))
    except Exception as error:
        raise CheckpointError(f"cannot read the checkpoint in {directory}: {first_line(error)}") from None
    state = restored["state"]
    for (path, got), want in zip(jax.tree_util.tree_leaves_with_path(state), jax.tree.leaves(abstract_state)):
        if got.shape != want.shape:  # orbax restores some layouts as saved, whatever the shapes asked for
            raise CheckpointError(f"cannot read the checkpoint in {directory}: {jax.tree_util.keystr(path)} has "
                                  f"shape {got.shape}, its settings make {want.shape}")
    return state


def state_bytes(abstract_state) -> int:
    """The bytes a state of these shapes holds (in memory, and about that on disk)."""
    return sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(abstract_state))
