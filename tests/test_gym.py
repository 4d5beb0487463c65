"""The Gymnasium adapters (uavland_jax.gym): Gymnasium's own env checker, gymnasium.make with the
env's settings, seeding, and the vector env against the JAX env it steps, autoreset included."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from uavland_jax.env import random as env_random
from uavland_jax.gym import ENV_ID, UAVLandingEnv, UAVLandingVectorEnv


@pytest.mark.parametrize("noise_std", [0.0, 2.0])
def test_gymnasiums_env_checker_passes(noise_std):
    check_env(UAVLandingEnv(trajectory="circular", noise_std=noise_std, window_len=20), skip_render_check=True)


def test_an_accelerometer_adds_its_three_values_to_the_space():
    env = UAVLandingEnv(trajectory="circular", accel_std=0.01)
    assert env.observation_space.shape == (15,)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def test_make_runs_1000_steps_with_the_spaces_it_declares():
    env = gymnasium.make(ENV_ID, trajectory="circular", noise_std=2.0)
    assert env.observation_space.shape == (12,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,) and (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
    env.action_space.seed(0)
    obs, info = env.reset(seed=0)
    ends = 0
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs.shape == (12,) and obs.dtype == np.float32 and np.isfinite(obs).all()
        assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
        assert not (terminated and truncated) and set(info) >= {"dist", "success", "crash"}
        if terminated or truncated:
            ends += 1
            obs, info = env.reset()
    assert ends >= 1  # 1000 steps hold more than one 600-step episode
    noiseless = gymnasium.make(ENV_ID, trajectory=("linear", "random2"), task="tracking", dropout_prob=0.1,
                               latency_steps=2, action_dims=3)
    obs, _ = noiseless.reset(seed=3)
    assert noiseless.action_space.shape == (3,)
    for _ in range(50):
        assert noiseless.observation_space.contains(obs)  # without noise the readings keep the state's bounds
        obs, *_ = noiseless.step(noiseless.action_space.sample())


def test_same_seed_same_episode_other_seed_another():
    def episode(seed):
        env = gymnasium.make(ENV_ID, trajectory=("linear", "circular", "random1", "random2"), noise_std=(0.0, 2.0))
        first, _ = env.reset(seed=seed)
        actions = np.random.default_rng(0).uniform(-1, 1, (30, 2)).astype(np.float32)
        return np.stack([first] + [env.step(a)[0] for a in actions])

    np.testing.assert_array_equal(episode(5), episode(5))
    assert not np.array_equal(episode(5), episode(6))


@pytest.mark.slow
def test_vector_env_steps_the_jax_env_and_resets_finished_envs_on_the_next_step():
    n = 16
    envs = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                              trajectory=("linear", "random2"), init_offset_max=0.5)
    assert isinstance(envs.unwrapped, UAVLandingVectorEnv)
    assert envs.single_observation_space.shape == (12,) and envs.observation_space.shape == (n, 12)
    assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    uav = envs.unwrapped.uav
    seeds = list(range(100, 100 + n))
    step, reset = jax.jit(jax.vmap(uav.step)), jax.jit(jax.vmap(uav.reset_from_seed))
    obs, info = envs.reset(seed=seeds)
    reference = reset(jnp.asarray(seeds, jnp.uint32))
    np.testing.assert_array_equal(obs, reference.obs)
    rng, finished, restarts = np.random.default_rng(1), np.zeros(n, bool), 0
    for _ in range(700):
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        obs, reward, terminated, truncated, info = envs.step(actions)
        assert obs.dtype == np.float32 and reward.shape == terminated.shape == truncated.shape == (n,)
        assert set(info) >= {"success", "_success"}
        stepped = step(reference, jnp.asarray(actions))
        fresh = reset(env_random.hash32(reference.pipeline_state.seed + jnp.uint32(0x9E3779B9)))
        reference = jax.tree.map(lambda a, b: jnp.where(finished.reshape((-1,) + (1,) * (a.ndim - 1)), a, b),
                                 fresh, stepped)
        # One jitted program against two: XLA may round differently where it fuses.
        np.testing.assert_allclose(obs, reference.obs, atol=1e-3)
        np.testing.assert_allclose(reward, reference.reward, atol=1e-3)
        np.testing.assert_array_equal(terminated | truncated, np.asarray(reference.done) > 0)
        # A finished env's next step is its new episode's first: reward 0, neither flag.
        assert (reward[finished] == 0).all() and not (terminated | truncated)[finished].any()
        restarts += int(finished.sum())
        finished = terminated | truncated
    assert restarts >= n  # every env ran out its 600 steps at least once
    assert (info["success"] >= 0).all()


def test_the_vector_env_refuses_a_seed_list_of_the_wrong_length():
    with pytest.raises(ValueError, match="one seed or 4"):
        UAVLandingVectorEnv(4).reset(seed=[1, 2])


def test_an_action_of_another_shape_is_refused():
    env = UAVLandingEnv(trajectory="linear")
    env.reset(seed=0)
    for action in (np.zeros(3), np.zeros(1), np.zeros((1, 2)), 0.5):
        with pytest.raises(ValueError, match=r"shape \(2,\)"):
            env.step(action)
    envs = UAVLandingVectorEnv(4, trajectory="linear")
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(4, 2\)"):
        envs.step(np.zeros((2, 2)))


def test_a_finished_episode_is_not_stepped_on_without_reset():
    env = UAVLandingEnv(trajectory="linear", max_steps=5)
    with pytest.raises(gymnasium.error.ResetNeeded, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=0)
    for _ in range(5):
        *_, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
    assert truncated and not terminated
    with pytest.raises(gymnasium.error.ResetNeeded, match="episode has ended"):
        env.step(np.zeros(2, np.float32))
    env.reset()
    assert not any(env.step(np.zeros(2, np.float32))[2:4])  # a new episode steps again
    with pytest.raises(gymnasium.error.ResetNeeded):
        UAVLandingVectorEnv(2).step(np.zeros((2, 2), np.float32))
