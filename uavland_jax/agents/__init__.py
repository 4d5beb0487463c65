"""Learning agents: the off-policy loop every learner shares (off_policy.py), the DDPG and DQN
families, every algorithm by name (registry.py) and Brax's SAC and PPO (brax_peers.py)."""

from uavland_jax.agents.off_policy import Agent, OffPolicyTrainer, ReplayConfig, TrainState
from uavland_jax.agents.registry import ALGOS, default_config, make_agent

__all__ = ["ALGOS", "Agent", "OffPolicyTrainer", "ReplayConfig", "TrainState", "default_config", "make_agent"]
