"""The NumPy and Gymnasium-style references (env/numpy_reference.py, benchmarks/throughput.py's
baseline) compute the JAX env's dynamics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax import UAVLanding
from uavland_jax.env import PAPER_TRAJECTORIES
from uavland_jax.env.numpy_reference import GymStyleEnv, NumpyEnvs


@pytest.mark.slow
def test_numpy_and_gym_style_references_agree_with_the_jax_env():
    env = UAVLanding(trajectory=PAPER_TRAJECTORIES, noise_std=2.0,
                     dropout_prob=0.1, window_len=50)
    n, steps = 64, 40
    seeds = np.asarray(jax.random.bits(jax.random.key(0), (n,), jnp.uint32))
    actions = np.asarray(jax.random.uniform(jax.random.key(1), (steps, n, 2), minval=-1, maxval=1))
    state = jax.vmap(env.reset_from_seed)(jnp.asarray(seeds))
    vectorised = NumpyEnvs(env.params)
    vectorised.reset(seeds)
    single = GymStyleEnv(env.params)
    single.reset(int(seeds[5]))
    step = jax.jit(jax.vmap(env.step))
    assert len(set(vectorised.kind.tolist())) == 4  # every trajectory is exercised
    for t in range(steps):
        state = step(state, jnp.asarray(actions[t]))
        obs, reward, done = vectorised.step(actions[t])
        obs_one, reward_one, _ = single.step(actions[t, 5])
        np.testing.assert_allclose(obs, state.obs, atol=1e-3)  # erfinv differs in the last bits
        np.testing.assert_allclose(vectorised.uav_pos, state.pipeline_state.uav_pos, atol=1e-4)
        np.testing.assert_allclose(vectorised.plat_pos, state.pipeline_state.plat_pos, atol=1e-4)
        np.testing.assert_allclose(reward, state.reward, atol=1e-4)
        np.testing.assert_array_equal(done, np.asarray(state.done) > 0)
        np.testing.assert_allclose(obs_one, obs[5], atol=1e-5)
        np.testing.assert_allclose(reward_one, reward[5], atol=1e-5)
