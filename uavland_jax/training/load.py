"""The one loader of train.py's runs, for every algorithm: a run folder (or its checkpoints
folder, or one checkpoint) in, the policy and what it was trained with out."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Callable, NamedTuple

import jax

from uavland_jax.agents import brax_peers
from uavland_jax.agents.off_policy import OffPolicyTrainer, TrainState
from uavland_jax.control.base import WithParams
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.env import EnvParams
from uavland_jax.training.checkpoint import CheckpointError, load_state, read_meta, verified_step
from uavland_jax.training.settings import TrainArgs, abstract_state, args_from_meta, build, experiment

POLICIES = ("best", "last")
READ_ATTEMPTS = 3  # a checkpoint removed under the reader: tries the newest intact one again, this often


class SavedPolicy(NamedTuple):
    algo: str
    controller: Callable  # make(env) -> Controller, the greedy policy on an env with action_dims=3
    settings: dict  # the agent's config as trained (Brax's: its algorithm's settings)
    env_params: EnvParams  # the training mix
    run_dir: Path | None  # None: an exported controller (deploy/), no run
    meta: dict  # the checkpoint's record (args, env, in-training evaluation, best)
    params: object = None  # the greedy policy's parameters (an off-policy run's; deploy/export.py reads them)
    hybrid: HybridStrategy | None = None  # its perception and command (the same)
    actor: Callable | None = None  # actor(params, input) -> action in [-1, 1], the greedy network (the same)

    def flown_with(self, **strategy) -> Callable:
        """make(env) -> Controller: the same actor, its HybridStrategy's fields `strategy` changed (its
        filter's configuration `kalman`, its vertical, ...; an off-policy run's or an exported controller's)."""
        if self.actor is None:
            raise ValueError(f"a {self.algo} policy has no strategy of ours to configure")
        hybrid = dataclasses.replace(self.hybrid, **strategy)
        return lambda env: hybrid_controller(env, hybrid, lambda x: self.actor(self.params, x))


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


def _open(path: Path, read: Callable):
    """read(checkpoints folder, step, meta, saved settings) of the checkpoint at `path`. Asked for the
    newest, if the checkpoint is removed while it is read (a run training into that folder keeps its
    last two), the newest intact one then, with a one-line warning."""
    directory, asked = resolve(path)
    for attempt in range(READ_ATTEMPTS):
        step = verified_step(directory, asked)
        try:
            meta = read_meta(directory, step)
            try:
                args = args_from_meta(meta)
            except ValueError as error:
                raise CheckpointError(f"cannot use the checkpoint in {directory}: {error}") from None
            return read(directory, step, meta, args)
        except CheckpointError:
            if asked is not None or (directory / str(step)).is_dir() or attempt == READ_ATTEMPTS - 1:
                raise
        print(f"warning: skipped checkpoint {directory / str(step)}: removed while it was read (a run is training "
              "into this folder); reading the newest intact one", file=sys.stderr)


def restore_training(directory: Path, step: int, args: TrainArgs) -> tuple[OffPolicyTrainer, TrainState]:
    """The trainer `args` build and the state of checkpoint `step` of `directory` (its meta already
    verified when it was found)."""
    if args.family == "brax":
        raise CheckpointError(f"{directory} holds a Brax run: Brax's own loop cannot resume")
    try:
        trainer, _ = build(args)
    except ValueError as error:
        raise CheckpointError(f"the checkpoint in {directory} does not build with this version: {error}") from None
    return trainer, load_state(directory, step, abstract_state(trainer, args.num_seeds))


def load_training(path: Path, **overrides) -> tuple[OffPolicyTrainer, TrainState, TrainArgs, dict]:
    """(trainer, state batched over the run's seeds, settings, meta) of an off-policy run's
    checkpoint at `path`; `overrides` replace saved settings (train.py --resume: time budget, devices)."""
    def read(directory, step, meta, args):
        args = dataclasses.replace(args, **overrides)
        return (*restore_training(directory, step, args), args, meta)

    return _open(path, read)


def load_policy(path: Path, agent: int = 0, *, which: str = "best") -> SavedPolicy:
    """One agent's greedy policy from a run: its best-evaluated parameters or its last ones (a
    Brax run has one agent and its final parameters)."""
    if not isinstance(agent, int) or isinstance(agent, bool):
        raise TypeError(f"agent must be an agent's index, got {agent!r}")
    return _load(path, lambda args: [agent], which)[0]


def load_agents(path: Path, *, which: str = "best") -> list[SavedPolicy]:
    """Every agent's greedy policy from a run, in order (a --num-seeds run's, from one restore)."""
    return _load(path, lambda args: range(args.num_seeds), which)


def _load(path: Path, agents: Callable, which: str) -> list[SavedPolicy]:
    if which not in POLICIES:
        raise ValueError(f"the policy must be one of {POLICIES}, got {which!r}")
    return _open(path, lambda directory, step, meta, args: _policies(directory, step, meta, args, agents(args), which))


def _policies(directory: Path, step: int, meta: dict, args: TrainArgs, agents, which: str) -> list[SavedPolicy]:
    if args.family == "brax":
        env_params = brax_peers.env_params(args.algo, args.env.params())
        state = load_state(directory, step, jax.eval_shape(lambda: brax_peers.policy_template(args.algo)))
        settings = {k: v for k, v in brax_peers.settings(args.algo).items() if k != "network_factory"}
        kalman = args.kalman.config()
        return [SavedPolicy(args.algo, lambda env: brax_peers.brax_controller(args.algo, state, env, kalman),
                            settings, env_params, directory.parent, meta)]
    for agent in agents:
        if not 0 <= agent < args.num_seeds:
            raise ValueError(f"--agent must be in [0, {args.num_seeds}), got {agent}")
    evaluation = dataclasses.replace(args, devices=1)  # no training mesh
    trainer, state = restore_training(directory, step, evaluation)
    batched = state.best.params if which == "best" else trainer.policy_params(state)
    program = experiment(meta)  # every agent of a run, and of every run of the experiment, is one program
    policies = []
    for agent in agents:
        params = jax.tree.map(lambda x: x[agent], batched)
        controller = WithParams(trainer.controller, params, program=program)
        policies.append(SavedPolicy(args.algo, controller, dataclasses.asdict(args.agent_config), trainer.env.params,
                                    directory.parent, meta, params, trainer.policy, trainer.agent.greedy))
    return policies
