"""DDPG's losses (Eq. 7, Eq. 8) and soft target update (Eq. 9), params first, data last."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def critic_loss(critic_params, target_critic_params, target_actor_params, batch, *, actor_apply, critic_apply, gamma):
    """Eq. 7: mean squared error to r + gamma * discount * Q'(s', mu'(s')). Returns (loss, mean Q)."""
    next_action = actor_apply(target_actor_params, batch.next_actor_obs)
    next_q = critic_apply(target_critic_params, batch.next_critic_obs, next_action)
    target = jax.lax.stop_gradient(batch.reward + gamma * batch.discount * next_q)
    q = critic_apply(critic_params, batch.critic_obs, batch.action)
    return jnp.mean((q - target) ** 2), jnp.mean(q)


def actor_loss(actor_params, critic_params, batch, *, actor_apply, critic_apply):
    """Eq. 8 as a loss: its gradient is -mean(dQ/da * dmu/dtheta)."""
    action = actor_apply(actor_params, batch.actor_obs)
    return -jnp.mean(critic_apply(critic_params, batch.critic_obs, action))


def soft_update(target_params, online_params, tau):
    """Eq. 9: theta' <- tau * theta + (1 - tau) * theta'."""
    return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target_params, online_params)
