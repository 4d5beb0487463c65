import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode, run, truth
from uavland_jax.env import UAVLanding

STEPS = 200


def hover_actions(n=STEPS):
    return jnp.zeros((n, 2))


@pytest.mark.parametrize("length, start", [(1, 1), (37, 50), (60, STEPS - 60)])
def test_window_holds_observation_bit_for_bit_for_exactly_L_steps(key, length, start):
    env = UAVLanding(trajectory="random2", noise_std=1.0, max_steps=STEPS)
    state = env.reset_with(key, episode(noise_std=1.0, window_len=length, window_start=start))
    obs = np.concatenate([np.asarray(state.obs)[None], np.asarray(run(env, state, hover_actions()).obs)])
    held = [t for t in range(1, STEPS + 1) if np.array_equal(obs[t], obs[t - 1])]
    assert held == list(range(start, start + length))


def test_window_start_drawn_inside_the_episode(key):
    env = UAVLanding(window_len=(0, 50, 300), max_steps=STEPS + 200)
    states = jax.vmap(env.reset)(jax.random.split(key, 4000))
    ep = states.pipeline_state.episode
    assert set(np.unique(ep.window_len)) == {0, 50, 300}
    assert int(ep.window_start.min()) >= 1
    assert bool(jnp.all(ep.window_start + ep.window_len <= env.params.max_steps))


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [0.5, 2.0, 4.0])
def test_empirical_noise_sigma(key, sigma):
    env = UAVLanding(trajectory="linear", noise_std=sigma)
    states = jax.vmap(env.reset)(jax.random.split(key, 2000))
    steps = jax.vmap(lambda s: run(env, s, hover_actions(50)))(states)
    err = np.asarray(steps.obs - truth(steps.pipeline_state)).reshape(-1, 12)
    assert np.abs(err.mean(0)).max() < 0.02 * sigma
    np.testing.assert_allclose(err.std(0), sigma, rtol=0.03)
    # Gaussian, not merely the right variance: about 4.55 % beyond 2 sigma.
    assert abs(np.mean(np.abs(err) > 2 * sigma) - 0.0455) < 0.003


def test_noise_on_uav_off_leaves_the_uav_values_exact(key):
    env = UAVLanding(noise_std=2.0, noise_on_uav=False)
    state = env.reset(key)
    sim = state.pipeline_state
    np.testing.assert_array_equal(state.obs[:3], sim.uav_pos)
    assert not np.allclose(state.obs[6:8], sim.plat_pos[:2])


@pytest.mark.slow
def test_dropout_rate(key):
    env = UAVLanding(trajectory="random2", noise_std=1.0, dropout_prob=0.3)
    states = jax.vmap(env.reset)(jax.random.split(key, 500))
    steps = jax.vmap(lambda s: run(env, s, hover_actions(100)))(states)
    obs = np.concatenate([np.asarray(states.obs)[:, None], np.asarray(steps.obs)], axis=1)
    held = np.all(obs[:, 1:] == obs[:, :-1], axis=-1)
    assert abs(held.mean() - 0.3) < 0.01


def test_latency_delays_the_observation_by_k_steps(key):
    k = 3
    env = UAVLanding(trajectory="circular", latency_steps=k)
    state = env.reset(key)
    steps = run(env, state, jnp.tile(jnp.array([[0.3, -0.2]]), (40, 1)))
    np.testing.assert_array_equal(np.asarray(steps.obs)[k:], np.asarray(truth(steps.pipeline_state))[:-k])
    # Before k readings exist, the sensor repeats its first one.
    np.testing.assert_array_equal(np.asarray(steps.obs)[:k], np.broadcast_to(state.obs, (k, 12)))


def test_one_jit_sweeps_sigma_through_traced_episode_params(key):
    env = UAVLanding(trajectory="linear")
    sigmas = jnp.repeat(jnp.array([0.0, 1.0, 3.0]), 1000)
    episodes = jax.vmap(lambda s: episode(noise_std=s))(sigmas)
    states = jax.jit(jax.vmap(env.reset_with))(jax.random.split(key, sigmas.shape[0]), episodes)
    err = np.asarray(states.obs - truth(states.pipeline_state)).reshape(3, 1000 * 12)
    np.testing.assert_allclose(err.std(axis=1), [0.0, 1.0, 3.0], atol=0.05)
