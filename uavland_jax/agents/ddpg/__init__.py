"""DDPG (§3.2) for the hybrid strategy's horizontal tracking module."""

from uavland_jax.agents.ddpg.agent import DDPGConfig, DDPGState, make_agent
from uavland_jax.agents.ddpg.losses import actor_loss, critic_loss, soft_update
from uavland_jax.agents.ddpg.networks import Actor, Critic

__all__ = ["Actor", "Critic", "DDPGConfig", "DDPGState", "actor_loss", "critic_loss", "make_agent", "soft_update"]
