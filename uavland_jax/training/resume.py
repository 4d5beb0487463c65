"""What continuing a run may change: the saved settings hold, and a --resume invocation sets only
where the run is, its own time budget, devices and processes."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import jax
import numpy as np

from uavland_jax.agents.off_policy import OffPolicyTrainer, TrainState
from uavland_jax.checks import require_room
from uavland_jax.files import write_atomically
from uavland_jax.training.checkpoint import CheckpointError, load_meta, set_aside, state_bytes, steps
from uavland_jax.training.load import restore_training
from uavland_jax.training.settings import GROUPS, RESUMABLE, TrainArgs, abstract_state, args_from_meta, build

UNPREFIXED = {"replay", *GROUPS}  # TrainArgs' groups whose flags have no prefix


def restore(cli: TrainArgs) -> tuple[TrainArgs, OffPolicyTrainer, TrainState, dict]:
    """(settings, trainer, state, checkpoint record) to continue the run in cli.run_dir from its
    newest checkpoint that verifies; newer, damaged ones are set aside (one warning line each).
    ValueError, one line, if it cannot be continued or `cli` changes its saved settings."""
    checkpoints = cli.run_dir / "checkpoints"
    try:
        step, meta = load_meta(checkpoints)
        saved = args_from_meta(meta)
    except (CheckpointError, ValueError) as error:
        raise ValueError(f"cannot resume: {error}") from None
    changed = changed_flags(cli, saved)
    if changed:
        raise ValueError(f"--resume continues {cli.run_dir} with its saved settings; these flags differ from them: "
                         f"{', '.join(changed)} (only --time-budget, --devices and the processes may change)")
    for newer in (s for s in steps(checkpoints) if s > step):  # damaged: out of the way of new saves
        print(f"warning: set aside checkpoint {newer} as {set_aside(checkpoints, newer).name}", file=sys.stderr)
    args = invocation(saved, cli)
    try:
        trainer, state = restore_training(checkpoints, step, args)
    except CheckpointError as error:
        raise ValueError(f"cannot resume: {error}") from None
    need = state_bytes(state)
    require_room(checkpoints, 2 * need, f"its checkpoints (two of {need / 1e9:.2f} GB)")
    return args, trainer, state, meta


def restore_elsewhere(cli: TrainArgs, meta: dict) -> tuple[TrainArgs, OffPolicyTrainer, TrainState]:
    """(settings, trainer, a zero state of the run's shapes) on a process other than 0 of a resumed
    run, from process 0's checkpoint record; process 0 sends the state into the template."""
    args = invocation(args_from_meta(meta), cli)
    trainer, _ = build(args)
    template = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), abstract_state(trainer, args.num_seeds))
    return args, trainer, template


def invocation(saved: TrainArgs, cli: TrainArgs) -> TrainArgs:
    """The saved run's settings with this invocation's (RESUMABLE) ones."""
    return dataclasses.replace(saved, **{name: getattr(cli, name) for name in RESUMABLE - {"resume"}})


def changed_flags(cli: TrainArgs, saved: TrainArgs) -> list[str]:
    """The flags given on the command line (off their defaults) whose values differ from the saved run's."""
    defaults = TrainArgs.defaults(cli.algo)
    changed = []
    for field in dataclasses.fields(TrainArgs):
        if field.name in RESUMABLE:
            continue
        given, default, kept = (getattr(a, field.name) for a in (cli, defaults, saved))
        if dataclasses.is_dataclass(given):
            prefix = "" if field.name in UNPREFIXED else f"{field.name}."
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
    write_atomically(metrics, "".join(line + "\n" for line in kept))
