"""The tracker under a residual actor (HybridStrategy's feedforward and centring gain), the tracker alone,
and the action penalty that keeps the actor near it."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from uavland_jax.agents.ddpg.agent import DDPGConfig
from uavland_jax.agents.ddpg.losses import actor_loss
from uavland_jax.agents.ddpg.networks import Actor
from uavland_jax.control.hybrid import HybridStrategy
from uavland_jax.control.tracker import tracker_controller
from uavland_jax.env import EnvParams
from uavland_jax.evaluation.protocols import Condition, Evaluator


def test_the_tracker_flies_under_the_actor_and_the_buffer_stores_the_actors_action():
    """The command is the actor's plus the platform's estimated velocity plus the gain times the estimated
    offset; the action stored for it is the actor's alone."""
    policy = HybridStrategy(EnvParams(action_dims=3), centring_gain=1.5, feedforward=True, vertical_priority=False)
    belief = policy.perceive_first(jnp.zeros(12))
    # The UAV 3 m up, the platform 0.5 m off at (0.4, -0.3) moving at (2, 1) m/s.
    mean = jnp.zeros(12).at[2].set(3.0).at[6:8].set(jnp.array([0.4, -0.3])).at[9:11].set(jnp.array([2.0, 1.0]))
    belief = belief.replace(mean=mean)
    command = policy.command(jnp.array([0.1, -0.2]), belief, jnp.int32(0))
    np.testing.assert_allclose(command[:2], [1.0 + 2.0 + 1.5 * 0.4, -2.0 + 1.0 - 1.5 * 0.3], rtol=1e-6)
    np.testing.assert_allclose(policy.executed_action(command, belief, jnp.int32(0)), [0.1, -0.2], atol=1e-6)
    alone = HybridStrategy(EnvParams(action_dims=3), centring_gain=1.5, vertical_priority=False)
    np.testing.assert_allclose(alone.command(jnp.array([0.1, -0.2]), belief, jnp.int32(0))[:2],
                               [1.0 + 1.5 * 0.4, -2.0 - 1.5 * 0.3], rtol=1e-6)


def test_the_centring_terms_speed_is_bounded_and_the_buffer_still_stores_the_actors_action():
    """With centring_limit the proportional term keeps its direction and is at most that fast; the feedforward
    and the actor's command are added as before."""
    policy = HybridStrategy(EnvParams(action_dims=3), centring_gain=1.5, centring_limit=3.0, feedforward=True,
                            vertical_priority=False)
    belief = policy.perceive_first(jnp.zeros(12))
    # 5 m off at (4, -3): the term would be (6, -4.5), 7.5 m/s; bounded, (2.4, -1.8).
    mean = jnp.zeros(12).at[2].set(3.0).at[6:8].set(jnp.array([4.0, -3.0])).at[9:11].set(jnp.array([2.0, 1.0]))
    belief = belief.replace(mean=mean)
    command = policy.command(jnp.array([0.1, -0.2]), belief, jnp.int32(0))
    np.testing.assert_allclose(command[:2], [1.0 + 2.0 + 2.4, -2.0 + 1.0 - 1.8], rtol=1e-6)
    np.testing.assert_allclose(policy.executed_action(command, belief, jnp.int32(0)), [0.1, -0.2], atol=1e-6)
    near = belief.replace(mean=mean.at[6:8].set(jnp.array([0.4, -0.3])))  # 0.75 m/s: inside the bound, as before
    np.testing.assert_allclose(policy.command(jnp.zeros(2), near, jnp.int32(0))[:2], [2.0 + 0.6, 1.0 - 0.45],
                               rtol=1e-6)
    with pytest.raises(ValueError, match="centring_limit must be >= 0"):
        HybridStrategy(EnvParams(action_dims=3), centring_limit=-1.0)


@pytest.mark.slow  # 11 s on 2 cores: the default tier keeps its margin under 5 minutes
def test_the_tracker_alone_lands_on_the_point_mass():
    """No actor: the feedforward and the proportional pull alone land on every trajectory (measured: 100 % of
    these episodes; with the gain at 0, following the platform's velocity alone, 12.5 %)."""
    evaluator = Evaluator({f"tracker {gain}": (lambda env, gain=gain: tracker_controller(env, gain=gain))
                           for gain in (0.0, 1.0)}, 16)
    landed = {name: float(evaluator.run(name, Condition("landing", 0.0))[0]["landed"].mean())
              for name in evaluator.controllers}
    assert landed["tracker 1.0"] >= 0.9 and landed["tracker 0.0"] < 0.5, landed


def test_the_action_penalty_pulls_the_actor_toward_the_tracker():
    """With a critic indifferent to the action, only the penalty moves the actor: its actions shrink; without
    the penalty they stay."""
    actor = Actor(hidden=8, action_size=2)
    params = actor.init(jax.random.key(1), jnp.zeros(4))
    params = jax.tree.map(lambda w: 3.0 * w, params)  # large actions to begin with
    batch = type("Batch", (), dict(actor_obs=jax.random.normal(jax.random.key(2), (64, 4)), critic_obs=None))
    flat = lambda p, x, a: jnp.full(a.shape[:-1], -50.0)  # noqa: E731  (Q the same whatever the action)

    def trained(penalty):
        opt = optax.sgd(0.01)
        state, p = opt.init(params), params
        for _ in range(50):
            grads = jax.grad(actor_loss)(p, None, batch, actor_apply=actor.apply, critic_apply=flat,
                                         action_penalty=penalty)
            updates, state = opt.update(grads, state)
            p = optax.apply_updates(p, updates)
        return float(jnp.mean(actor.apply(p, batch.actor_obs) ** 2))

    before = float(jnp.mean(actor.apply(params, batch.actor_obs) ** 2))
    assert trained(0.0) == pytest.approx(before, rel=1e-6)
    assert trained(0.1) < 0.5 * before


def test_a_negative_action_penalty_or_centring_limit_is_one_line():
    with pytest.raises(ValueError, match="action_penalty must be >= 0"):
        DDPGConfig(action_penalty=-0.1).validate()
    with pytest.raises(ValueError, match="centring_limit must be >= 0"):
        DDPGConfig(centring_limit=-1.0).validate()
    for name in ("action_penalty", "command_smoothing", "centring_gain"):  # a comparison alone let these through
        with pytest.raises(ValueError, match=f"{name} must be >= 0 and finite"):
            DDPGConfig(**{name: float("inf" if name != "command_smoothing" else "nan")}).validate()
    for bad in (dict(landing_smoothing=0.3), dict(command_history=1, landing_smoothing=float("inf"))):
        with pytest.raises(ValueError, match="landing_smoothing must be positive and finite"):
            DDPGConfig(**bad).validate()
    with pytest.raises(ValueError, match="command_smoothing .* needs command_history >= 1"):  # once only when built
        DDPGConfig(command_smoothing=0.1, command_history=0).validate()
