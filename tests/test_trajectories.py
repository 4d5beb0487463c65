import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import run
from uavland_jax.env import (
    PAPER_TRAJECTORIES,
    EnvParams,
    UAVLanding,
    register_trajectory,
    registered_trajectories,
    trajectories,
)

BUILT_IN = PAPER_TRAJECTORIES


@pytest.mark.slow
@pytest.mark.parametrize("name", BUILT_IN)
def test_platform_stays_in_arena_and_within_speed_limits(key, name):
    env = UAVLanding(trajectory=name, max_steps=4000)
    states = jax.vmap(env.reset)(jax.random.split(key, 128))
    steps = jax.jit(jax.vmap(lambda s: run(env, s, jnp.zeros((4000, 2)))))(states)
    pos, vel = np.asarray(steps.pipeline_state.plat_pos), np.asarray(steps.pipeline_state.plat_vel)
    half = np.array(env.params.half_arena)
    assert np.all(np.abs(pos[..., :2]) <= half + 1e-4)
    assert np.all(np.abs(vel[..., :2]) <= env.params.platform_v_max + 1e-4)
    assert np.all(pos[..., 2] == 0) and np.all(vel[..., 2] == 0)
    # The velocity integrates to the position (no teleporting at the walls).
    np.testing.assert_allclose(np.diff(pos[..., :2], axis=1), vel[:, 1:, :2] * env.params.dt, atol=2e-3)
    assert np.abs(vel[..., :2]).max() > 1.0  # it does move


def test_circular_stays_on_its_circle(key):
    env = UAVLanding(trajectory="circular", max_steps=4000)
    state = env.reset(key)
    aux = state.pipeline_state.traj_aux
    steps = run(env, state, jnp.zeros((4000, 2)))
    radius = np.linalg.norm(np.asarray(steps.pipeline_state.plat_pos[:, :2] - aux[:2]), axis=-1)
    np.testing.assert_allclose(radius, float(aux[2]), atol=1e-3)


@pytest.mark.slow
def test_trajectories_differ_in_roughness(key):
    """linear turns only at walls, random1 now and then, random2 at every step."""
    turning, change = {}, {}
    for name in BUILT_IN:
        env = UAVLanding(trajectory=name, max_steps=1000)
        states = jax.vmap(env.reset)(jax.random.split(key, 64))
        vel = jax.vmap(lambda s: run(env, s, jnp.zeros((1000, 2))))(states).pipeline_state.plat_vel
        dv = np.linalg.norm(np.diff(np.asarray(vel), axis=1), axis=-1)
        turning[name], change[name] = np.mean(dv > 1e-5), np.mean(dv)
    assert turning["linear"] < 0.02
    assert 0.1 < turning["random1"] < 0.9
    assert turning["random2"] > 0.99 and change["random2"] > 3 * change["random1"]


def test_user_trajectory_through_the_registry(key):
    def init(u, pos, params):
        return pos, jnp.array([0.0, 2.0]), jnp.zeros(trajectories.AUX_SIZE)

    def step(aux, pos, vel, u, params):  # a zig-zag: flips x velocity every 40 steps
        count = aux[0] + 1
        vx = jnp.where(jnp.mod(count, 80) < 40, 1.0, -1.0)
        return aux.at[0].set(count), jnp.array([vx, 2.0])

    register_trajectory("zigzag_test", init, step, overwrite=True)
    assert "zigzag_test" in registered_trajectories()
    env = UAVLanding(trajectory=("linear", "zigzag_test"))
    state = env.reset_with(key, env.sample_episode(jnp.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])))
    assert env.trajectory_names[int(state.pipeline_state.episode.trajectory)] == "zigzag_test"
    vel = run(env, state, jnp.zeros((100, 2))).pipeline_state.plat_vel
    np.testing.assert_allclose(vel[:39, 0], 1.0)
    np.testing.assert_allclose(vel[40:79, 0], -1.0)
    with pytest.raises(ValueError, match="already registered"):
        register_trajectory("zigzag_test", init, step)


@pytest.mark.slow  # 10-14 s on 2 cores
def test_mixed_batch_draws_every_trajectory(key):
    env = UAVLanding(trajectory=BUILT_IN, noise_std=(0.0, 1.0, 4.0))
    ep = jax.vmap(env.reset)(jax.random.split(key, 2000)).pipeline_state.episode
    counts = np.bincount(np.asarray(ep.trajectory), minlength=4)
    assert counts.min() > 400
    assert set(np.unique(np.asarray(ep.noise_std))) == {0.0, 1.0, 4.0}


def test_unknown_trajectory_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown trajectory 'spiral'"):
        EnvParams(trajectory="spiral")
