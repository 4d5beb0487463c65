"""DDPG (§3.2) for the hybrid strategy's horizontal tracking module."""

from uavland_jax.agents.ddpg.losses import actor_loss, critic_loss, soft_update
from uavland_jax.agents.ddpg.networks import Actor, Critic
from uavland_jax.agents.ddpg.train import DDPGConfig, TrainState, Trainer, Transition

__all__ = ["Actor", "Critic", "DDPGConfig", "TrainState", "Trainer", "Transition", "actor_loss", "critic_loss", "soft_update"]
