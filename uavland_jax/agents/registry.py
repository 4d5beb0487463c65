"""Every algorithm train.py and eval.py know, in one table: which agent family runs it, what it
sets in that family's config (its preset) and in the run's training mix and filter. A new
off-policy algorithm is an agent module and a line here; its flags (`--ddpg.*`, `--dqn.*`) and
checkpoints follow."""

from __future__ import annotations

import dataclasses
from types import MappingProxyType
from typing import Mapping, NamedTuple

from uavland_jax.agents import dqn
from uavland_jax.agents.ddpg import agent as ddpg
from uavland_jax.agents.off_policy import Agent
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env.params import EnvParams


class Family(NamedTuple):
    config: type  # the family's config dataclass (its defaults are the CLI's)
    make_agent: object  # (config, env params, kalman config) -> Agent
    decay_field: str  # the config's exploration-decay length, None meaning the whole run


class Algo(NamedTuple):
    family: str  # a FAMILIES key, or "brax" for Brax's own training loops (agents/brax_peers.py)
    preset: dict  # the family config's fields this algorithm sets
    about: str
    # The run's other settings it sets: {"env": EnvMix's fields, "kalman": FilterSettings' fields}.
    run: Mapping[str, dict] = MappingProxyType({})


FAMILIES = {
    "ddpg": Family(ddpg.DDPGConfig, ddpg.make_agent, "explore_decay_steps"),
    "dqn": Family(dqn.DQNConfig, dqn.make_agent, "epsilon_decay_steps"),
}

TD3_CRITICS = dict(twin_critics=True, policy_delay=2, target_noise=0.2)  # TD3's changes to DDPG
# The paper's own variant of the hybrid: its memoryless raw readings, a symmetric critic, no vertical priority.
FAITHFUL_CHANGES = dict(filter="none", asymmetric=False, vertical_priority=False)
# The vehicle-robust hybrid (docs/vehicles.md): a tracker under a residual actor that also sees its last command,
# smoothed commands, Table 2 holding where it climbs, trained over the point mass and the attitude plant with
# 0-2 steps of command delay, on a filter that reads the noise from the deck and estimates the vehicle's lag.
VEHICLE_CHANGES = dict(command_history=1, command_smoothing=0.1, feedforward=True, centring_gain=1.5,
                       centring_limit=2.0, action_penalty=0.1, vertical="hold")
VEHICLE_RUN = dict(env=dict(plant=("point_mass", "attitude"), command_delay=(0, 1, 2)),
                   kalman=dict(noise_from="deck", disturbance_std=1.0, platform_accel_std=20.0))
DEFAULT_ALGO = "ddpg-vehicles"  # train.py's
ALGOS = {
    "ddpg-vehicles": Algo("ddpg", VEHICLE_CHANGES, "the default: the hybrid over a tracker, trained on the point "
                          "mass and a slow, delayed vehicle, one controller for both", VEHICLE_RUN),
    "ddpg": Algo("ddpg", {}, "the paper's hybrid: DDPG flies vx, vy; Table 2 flies vz"),
    "ddpg-faithful": Algo("ddpg", FAITHFUL_CHANGES, "the hybrid as the paper built it: raw readings, memoryless, "
                          "a critic that sees them too, no vertical priority"),
    "ddpg-2d": Algo("ddpg", dict(vertical="fixed"), "DDPG flies vx, vy; a fixed-rate descent while aligned"),
    # ddpg-3d: with one critic it crashed or hovered; with rewards in the 1000s and a crash costing
    # 100 it dived for the platform at once; without the guide one agent in three hovered
    # (docs/tuning.md).
    "ddpg-3d": Algo("ddpg", dict(vertical="actor", reward="landing", terminal="both", reward_scale=0.01,
                                 crash_penalty=1000.0, guide=True, **TD3_CRITICS),
                    "the actor flies vz too, no rules (TD3's critics; Table 2 guides its early exploration)"),
    "td3": Algo("ddpg", TD3_CRITICS, "the hybrid, learned by TD3"),
    "dqn-single": Algo("dqn", dict(hierarchy="single"), "one DQN over discrete velocity commands"),
    # dqn-multi's three agents all landed >= 92.9 % of every trajectory at sigma 0 with the scale;
    # dqn-single's did not improve with it (docs/tuning.md).
    "dqn-multi": Algo("dqn", dict(hierarchy="multi", reward_scale=0.01), "an align/descend pair of DQNs"),
    # Brax's presets name its learner and perception (agents/brax_peers.py).
    "brax-sac": Algo("brax", dict(learner="sac", perception="raw"), "Brax's SAC, raw readings, Table 2 in the env"),
    "brax-ppo": Algo("brax", dict(learner="ppo", perception="raw"), "Brax's PPO, raw readings, Table 2 in the env"),
    "brax-sac-kf": Algo("brax", dict(learner="sac", perception="kalman"),
                        "Brax's SAC on our perception: the filter's estimate, Table 2 on it"),
    "brax-ppo-kf": Algo("brax", dict(learner="ppo", perception="kalman"),
                        "Brax's PPO on our perception: the filter's estimate, Table 2 on it"),
}


def family_of(algo: str) -> str:
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; known: {', '.join(ALGOS)}")
    return ALGOS[algo].family


def default_config(algo: str):
    """The algorithm's config: its family's defaults with its preset (None for Brax's, whose preset
    is read by agents/brax_peers.py)."""
    family = family_of(algo)
    if family not in FAMILIES:
        return None
    return dataclasses.replace(FAMILIES[family].config(), **ALGOS[algo].preset)


def run_config(algo: str, configs: Mapping[str, object]):
    """`algo`'s config from a run's config of every family by name (TrainArgs.family_configs): its
    own family's (None for Brax's); ValueError if another family's was changed, since its flags do
    not apply to `algo`."""
    own = family_of(algo)
    for name, family in FAMILIES.items():
        if name != own and configs[name] != family.config():
            raise ValueError(f"--{name}.* flags do not apply to --algo {algo}")
    return configs.get(own)


def make_agent(algo: str, env_params: EnvParams, config=None, kalman: KalmanConfig = KalmanConfig(),
               total_steps: int | None = None) -> Agent:
    """The algorithm's agent. `config`: its family's config (default: `default_config(algo)`), or a
    run's config of every family (checked by `run_config`); an exploration decay left at None spans
    `total_steps`."""
    family = FAMILIES.get(family_of(algo))
    if family is None:
        raise ValueError(f"{algo} trains in Brax's own loop, not as an off-policy agent")
    if isinstance(config, Mapping):
        config = run_config(algo, config)
    config = default_config(algo) if config is None else config
    if getattr(config, family.decay_field) is None and total_steps is not None:
        config = dataclasses.replace(config, **{family.decay_field: max(int(total_steps), 1)})
    return family.make_agent(config, env_params, kalman)
