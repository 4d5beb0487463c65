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


def actor_loss(actor_params, critic_params, batch, *, actor_apply, critic_apply, action_penalty=0.0):
    """Eq. 8 as a loss: its gradient is -mean(dQ/da * dmu/dtheta); with `action_penalty`, plus that times
    mean(a^2) in units of the batch's mean |Q| (scale-free, as TD3+BC's weighting: Fujimoto and Gu 2021), which
    keeps a residual actor near the tracker under it unless the critic sees a clear gain."""
    action = actor_apply(actor_params, batch.actor_obs)
    q = critic_apply(critic_params, batch.critic_obs, action)
    if not action_penalty:  # a static setting: the paper's loss computes nothing more
        return -jnp.mean(q)
    scale = jax.lax.stop_gradient(jnp.mean(jnp.abs(q)))
    return -jnp.mean(q) + action_penalty * scale * jnp.mean(jnp.sum(action**2, axis=-1))


def soft_update(target_params, online_params, tau):
    """Eq. 9: theta' <- tau * theta + (1 - tau) * theta'."""
    return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target_params, online_params)


def twin(critic_apply):
    """Applies a pair of critics (params stacked on a leading axis of 2): Q of shape (2, batch)."""
    return jax.vmap(critic_apply, in_axes=(0, None, None))


def td3_critic_loss(critic_params, target_critic_params, target_actor_params, batch, key, *, actor_apply,
                    critic_apply, gamma, noise, noise_clip):
    """TD3 (Fujimoto et al. 2018): both critics regress to r + gamma * discount * min_i Q'_i(s', a'),
    a' the target actor's action plus clipped Gaussian noise (target policy smoothing)."""
    next_action = actor_apply(target_actor_params, batch.next_actor_obs)
    smoothing = jnp.clip(noise * jax.random.normal(key, next_action.shape), -noise_clip, noise_clip)
    next_action = jnp.clip(next_action + smoothing, -1.0, 1.0)
    next_q = twin(critic_apply)(target_critic_params, batch.next_critic_obs, next_action).min(axis=0)
    target = jax.lax.stop_gradient(batch.reward + gamma * batch.discount * next_q)
    q = twin(critic_apply)(critic_params, batch.critic_obs, batch.action)
    return jnp.mean(jnp.sum((q - target) ** 2, axis=0)), jnp.mean(q[0])
