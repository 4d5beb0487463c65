"""Rebuild a trainer and its state from a checkpoint written by train.py."""

from __future__ import annotations

import functools
from pathlib import Path

import jax

from uavland_jax.agents.ddpg.train import DDPGConfig, TrainState, Trainer
from uavland_jax.checkpoint import CheckpointError, load_meta, load_state
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env import EnvParams, UAVLanding


def resolve(path: Path) -> tuple[Path, int | None]:
    """(checkpoints folder, step or None for the latest) from a run folder, its checkpoints
    folder or one checkpoint's folder."""
    path = Path(path)
    if not path.is_dir():
        raise CheckpointError(f"no checkpoint at {path}")
    if (path / "checkpoints").is_dir():
        return path / "checkpoints", None
    if path.name.isdigit():
        return path.parent, int(path.name)
    return path, None


def trainer_from_meta(meta: dict) -> Trainer:
    from uavland_jax.agents.dqn import HIERARCHIES, DQNTrainer  # dqn builds on this package

    args = meta["args"]
    env = UAVLanding(EnvParams(**meta["env"]))
    algo = args.get("algo", "ddpg")
    make = functools.partial(DQNTrainer, hierarchy=HIERARCHIES[algo]) if algo in HIERARCHIES else Trainer
    return make(env, DDPGConfig(**meta["ddpg"]), args["num_envs"], args["steps_per_epoch"], KalmanConfig(**meta["kalman"]))


def load_run(path: Path) -> tuple[Trainer, TrainState, dict]:
    """(trainer, state batched over the run's seeds, meta) of the checkpoint at `path`."""
    directory, step = resolve(path)
    step, meta = load_meta(directory, step)
    try:
        trainer = trainer_from_meta(meta)
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(f"the checkpoint in {directory} does not describe a run of this version: {error}") from None
    keys = jax.random.split(jax.random.PRNGKey(0), meta["args"]["num_seeds"])
    abstract = jax.eval_shape(jax.vmap(trainer.init), keys)
    return trainer, load_state(directory, step, abstract), meta
