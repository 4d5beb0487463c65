"""The Kalman filter: it beats the raw sensor on a noisy track, follows it at sigma 0, holds a
known deck height exactly, and does not reuse held observations."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode, truth
from uavland_jax import UAVLanding
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.control.kalman import KalmanConfig, kalman_init, kalman_step
from uavland_jax.env.params import LANDING
from uavland_jax.rollout import rollout


def constant_velocity_track(sigma, steps=400, seed=0):
    """UAV hovering (zero command), platform at constant velocity: true and observed states."""
    env = UAVLanding(task="tracking", trajectory="linear", action_dims=3)
    state = env.reset_with(jax.random.key(seed), episode(0, sigma))
    zero = env.velocity_to_action(jnp.zeros(3))

    def body(s, _):
        s = env.step(s, zero)
        return s, (truth(s.pipeline_state), s.obs)

    first = (truth(state.pipeline_state), state.obs)
    _, (true, obs) = jax.lax.scan(body, state, None, length=steps)
    return env, first, true, obs


def filtered(env, first_obs, obs, config=KalmanConfig()):
    def body(kf, o):
        kf = kalman_step(kf, jnp.zeros(3), o, env.params, config)
        return kf, kf.mean
    return jax.lax.scan(body, kalman_init(first_obs, env.params, config), obs)[1]


def test_filter_reduces_the_error_of_a_noisy_constant_velocity_track():
    sigma = 2.0
    env, (_, first_obs), true, obs = constant_velocity_track(sigma)
    est = filtered(env, first_obs, obs)
    late = slice(100, None)
    rel = lambda x: x[:, 6:8] - x[:, 0:2]  # noqa: E731
    raw_err = np.sqrt(np.mean((rel(obs) - rel(true))[late] ** 2))
    kf_err = np.sqrt(np.mean((rel(est) - rel(true))[late] ** 2))
    assert raw_err > 2.0  # sqrt(2) * sigma per axis
    assert kf_err < 0.5 * raw_err
    vel_err = np.sqrt(np.mean((est[:, 9:11] - true[:, 9:11])[late] ** 2))
    assert vel_err < 0.5 * sigma


def test_filter_follows_the_sensor_at_sigma_zero():
    env, (_, first_obs), true, obs = constant_velocity_track(0.0, steps=50)
    est = filtered(env, first_obs, obs)
    np.testing.assert_allclose(est, true, atol=0.02)


def test_held_observations_are_not_fused_twice():
    env, (_, first_obs), _, obs = constant_velocity_track(3.0, steps=2)
    p = env.params
    kf = kalman_step(kalman_init(first_obs, p), jnp.zeros(3), obs[0], p)
    again = kalman_step(kf, jnp.zeros(3), obs[0], p)  # the sensor held its reading
    # Held: only the prediction, so every variance grows instead of shrinking (but the known deck's, 0).
    assert (again.cov[:5, 0] > kf.cov[:5, 0]).all()
    assert (again.cov[5] == 0).all()


def test_a_known_deck_height_is_held_exactly_through_noisy_readings():
    """A ground platform's top is a fact, not a state: as one, noisy readings walked it 0.1-0.3 m."""
    env, (_, first_obs), _, obs = constant_velocity_track(4.0, steps=400)
    est = filtered(env, first_obs, obs)
    np.testing.assert_array_equal(est[:, 8], KalmanConfig().platform_top)
    np.testing.assert_array_equal(est[:, 11], 0.0)


@pytest.mark.slow
def test_hybrid_without_filter_matches_the_env_rules():
    """The 'none' perception reads the raw observation: with the same actor it flies exactly the
    vz that the env's own Table 2 (action_dims=2) flies."""
    kwargs = dict(task="landing", trajectory="random1", noise_std=1.0)
    env3, env2 = UAVLanding(action_dims=3, **kwargs), UAVLanding(action_dims=2, **kwargs)
    policy = HybridStrategy(env3.params, filter="none")
    actor = lambda x: jnp.tanh(x[..., 6:8] - x[..., 0:2])  # noqa: E731  any fixed function of the input
    hybrid = hybrid_controller(env3, policy, actor)
    key = jax.random.key(3)
    records3 = rollout(env3, hybrid, key, 8, 200)

    def act2(carry, obs):
        carry, action = hybrid.act(carry, obs)
        return carry, action[:2]

    records2 = rollout(env2, hybrid._replace(act=act2), key, 8, 200)
    np.testing.assert_allclose(records3["height"], records2["height"], atol=1e-4)
    np.testing.assert_allclose(records3["dist"], records2["dist"], atol=1e-4)


def test_vertical_priority_leaves_the_descent_its_acceleration():
    env = UAVLanding(task="landing", action_dims=3)
    known_height = KalmanConfig(known_start=False)  # take the height from the observation below
    policy = HybridStrategy(env.params, kalman=known_height)
    p = env.params
    belief = policy.perceive_first(jnp.zeros(12).at[2].set(0.5).at[5].set(-1.5))  # descending at 1.5 m/s
    command = policy.command(jnp.array([1.0, -1.0]), belief, LANDING)  # a hard horizontal demand
    gain = (1.0 - np.exp(-p.dt / p.tau)) / p.dt
    accel = gain * (np.asarray(command) - np.asarray(belief.mean[3:6]))
    assert np.linalg.norm(accel) <= p.accel_max * (1 + 1e-5)
    np.testing.assert_allclose(command[2], -0.25, rtol=1e-5)  # Table 2's 0.5 h, untouched
    free_policy = HybridStrategy(env.params, kalman=known_height, vertical_priority=False)
    free = free_policy.command(jnp.array([1.0, -1.0]), belief, LANDING)
    np.testing.assert_allclose(free[:2], [10.0, -10.0])


@pytest.mark.parametrize("bad, says", [
    (dict(uav_vel_std=-0.01), "uav_vel_std must be >= 0 and finite"),
    (dict(platform_accel_std=float("nan")), "platform_accel_std must be >= 0 and finite"),
    (dict(noise_inflation=0.0), "noise_inflation must be positive and finite"),
    (dict(noise_prior_count=float("inf")), "noise_prior_count must be positive and finite"),
    (dict(disturbance_std=-1.0), "disturbance_std must be positive and finite"),
    (dict(platform_top=float("nan")), "platform_top must be finite or None"),
])
def test_a_filter_setting_out_of_range_is_one_clear_error(bad, says):
    """A library user's KalmanConfig is checked as train.py's flags are: a negative or NaN noise would be a
    filter that silently trusts or ignores its readings."""
    with pytest.raises(ValueError, match=says) as error:
        KalmanConfig(**bad)
    assert "\n" not in str(error.value)
