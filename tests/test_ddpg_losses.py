"""DDPG's losses and target update against hand-computed values, and a probe with a known answer."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from uavland_jax.agents.ddpg import Actor, Critic, actor_loss, critic_loss, soft_update
from uavland_jax.agents.off_policy import Transition


def linear_actor(params, obs):
    return params["w"] * obs[..., :1]


def linear_critic(params, obs, action):
    return params["c"] * obs[..., 0] + params["d"] * action[..., 0]


def batch(**changes):
    fields = dict(
        actor_obs=jnp.array([[1.0], [2.0]]), critic_obs=jnp.array([[1.0], [2.0]]), action=jnp.array([[0.5], [-1.0]]),
        reward=jnp.array([1.0, -2.0]), discount=jnp.array([1.0, 0.0]),
        next_actor_obs=jnp.array([[3.0], [4.0]]), next_critic_obs=jnp.array([[3.0], [4.0]]))
    fields.update(changes)
    return Transition(**fields)


def test_critic_loss_matches_hand_computation():
    critic, target_critic, target_actor = {"c": 2.0, "d": 1.0}, {"c": 1.0, "d": 3.0}, {"w": 0.5}
    loss, mean_q = critic_loss(critic, target_critic, target_actor, batch(),
                               actor_apply=linear_actor, critic_apply=linear_critic, gamma=0.9)
    # Q(s, a) = 2 s + a: 2.5, 3.0. Targets: 1 + 0.9 * (3 + 3 * 1.5) = 7.75; -2 + 0 = -2.
    expected = ((2.5 - 7.75) ** 2 + (3.0 + 2.0) ** 2) / 2
    np.testing.assert_allclose(loss, expected, rtol=1e-6)
    np.testing.assert_allclose(mean_q, 2.75, rtol=1e-6)


def test_critic_loss_does_not_differentiate_through_the_target():
    params = {"c": 2.0, "d": 1.0}
    grad = jax.grad(lambda p: critic_loss(p, p, {"w": 0.5}, batch(), actor_apply=linear_actor,
                                          critic_apply=linear_critic, gamma=0.9)[0])(params)
    # dL/dc = mean(2 (Q - y) s) with y fixed: Q = 2.5, 3.0; y = 1 + 0.9 * (6 + 1.5) = 7.75, -2.
    np.testing.assert_allclose(grad["c"], (2 * (2.5 - 7.75) * 1 + 2 * (3.0 + 2.0) * 2) / 2, rtol=1e-6)


def test_actor_loss_and_its_gradient():
    actor, critic = {"w": 0.5}, {"c": 2.0, "d": 3.0}
    loss, grad = jax.value_and_grad(actor_loss)(actor, critic, batch(), actor_apply=linear_actor,
                                                critic_apply=linear_critic)
    # mu(s) = 0.5 s: 0.5, 1.0; Q = 2 s + 3 mu = 3.5, 7.0; loss = -5.25; dloss/dw = -mean(3 s) = -4.5.
    np.testing.assert_allclose(loss, -5.25, rtol=1e-6)
    np.testing.assert_allclose(grad["w"], -4.5, rtol=1e-6)


def test_soft_update_is_eq9():
    target, online = {"a": jnp.array([0.0, 10.0])}, {"a": jnp.array([1.0, 0.0])}
    np.testing.assert_allclose(soft_update(target, online, 0.1)["a"], [0.1, 9.0], rtol=1e-6)
    np.testing.assert_allclose(soft_update(target, online, 1.0)["a"], online["a"])


@pytest.mark.slow
@pytest.mark.parametrize("best", [0.6, -0.3])
def test_probe_bandit_is_solved(best):
    """One-step probe: reward -(a - best)^2 for every state, no bootstrapping. The optimal action is
    known, and the actor must learn it through the critic (Eq. 7 and Eq. 8 only)."""
    actor, critic = Actor(hidden=16, action_size=1), Critic(hidden=32)
    key_a, key_c, key = jax.random.split(jax.random.key(0), 3)
    obs = jnp.zeros((1, 3))
    actor_params, critic_params = actor.init(key_a, obs), critic.init(key_c, obs, jnp.zeros((1, 1)))
    opt_a, opt_c = optax.adam(3e-3), optax.adam(1e-2)
    state = (actor_params, critic_params, opt_a.init(actor_params), opt_c.init(critic_params))

    def step(state, key):
        actor_params, critic_params, sa, sc = state
        k_obs, k_act = jax.random.split(key)
        s = jax.random.uniform(k_obs, (256, 3), minval=-1, maxval=1)
        a = jax.random.uniform(k_act, (256, 1), minval=-1, maxval=1)
        data = Transition(s, s, a, -((a[:, 0] - best) ** 2), jnp.zeros(256), s, s)
        grads = jax.grad(lambda p: critic_loss(p, p, actor_params, data, actor_apply=actor.apply,
                                               critic_apply=critic.apply, gamma=0.9)[0])(critic_params)
        updates, sc = opt_c.update(grads, sc)
        critic_params = optax.apply_updates(critic_params, updates)
        grads = jax.grad(actor_loss)(actor_params, critic_params, data, actor_apply=actor.apply,
                                     critic_apply=critic.apply)
        updates, sa = opt_a.update(grads, sa)
        return (optax.apply_updates(actor_params, updates), critic_params, sa, sc), None

    state, _ = jax.lax.scan(step, state, jax.random.split(key, 3000))
    probe = jax.random.uniform(jax.random.key(1), (64, 3), minval=-1, maxval=1)
    np.testing.assert_allclose(actor.apply(state[0], probe), best, atol=0.1)  # from about 0 at init
