"""The JAX dynamics against a small NumPy reference, and analytic cases."""

import jax
import jax.numpy as jnp
import numpy as np

from helpers import episode, run
from uavland_jax.env import EnvParams, UAVLanding
from uavland_jax.env.dynamics import uav_step


def numpy_uav_step(pos, vel, command, p: EnvParams):
    """Reference: first-order lag, exact for a held command, accel-norm bound, limits, Euler."""
    low = np.array([-p.uav_vxy_max, -p.uav_vxy_max, -p.uav_vz_paper[1]])
    high = np.array([p.uav_vxy_max, p.uav_vxy_max, -p.uav_vz_paper[0]])
    command = np.clip(command, low, high)
    accel = (command - vel) * (1 - np.exp(-p.dt / p.tau)) / p.dt
    norm = np.linalg.norm(accel)
    if norm > p.accel_max:
        accel *= p.accel_max / norm
    vel = np.clip(vel + accel * p.dt, low, high)
    pos = pos + vel * p.dt
    pos[2] = max(pos[2], 0.0)
    return pos, vel


def numpy_linear_platform(pos, vel, steps, p: EnvParams):
    half = np.array(p.half_arena)
    out = []
    for _ in range(steps):
        vel = np.clip(vel, -p.platform_v_max, p.platform_v_max)
        ahead = pos + vel * p.dt
        vel = np.where(ahead > half, -np.abs(vel), vel)
        vel = np.where(ahead < -half, np.abs(vel), vel)
        pos = np.clip(pos + vel * p.dt, -half, half)
        out.append(pos)
    return np.array(out)


def test_uav_step_matches_numpy_reference():
    p = EnvParams(action_dims=3)
    rng = np.random.default_rng(0)
    pos, vel = np.array([0.0, 0.0, 5.0]), np.zeros(3)
    jpos, jvel = jnp.asarray(pos, jnp.float32), jnp.asarray(vel, jnp.float32)
    step = jax.jit(lambda x, v, c: uav_step(x, v, c, p))
    for _ in range(400):
        command = rng.uniform(-15, 15, size=3)
        pos, vel = numpy_uav_step(pos, vel, command, p)
        jpos, jvel = step(jpos, jvel, jnp.asarray(command, jnp.float32))
    np.testing.assert_allclose(jvel, vel, atol=1e-4)
    np.testing.assert_allclose(jpos, pos, atol=1e-3)


def test_first_order_response_analytic():
    # Small command: the acceleration bound is inactive, so v(t) = c (1 - exp(-t / tau)) exactly.
    p = EnvParams(action_dims=3)
    pos, vel = jnp.array([0.0, 0.0, 5.0]), jnp.zeros(3)
    command = jnp.array([1.0, -0.5, 0.0])
    for n in range(1, 41):
        pos, vel = uav_step(pos, vel, command, p)
        np.testing.assert_allclose(vel, command * (1 - np.exp(-n * p.dt / p.tau)), atol=1e-5)


def test_acceleration_bound_and_velocity_limits():
    p = EnvParams(action_dims=3)
    pos, vel = jnp.array([0.0, 0.0, 5.0]), jnp.zeros(3)
    prev = vel
    for _ in range(200):
        pos, vel = uav_step(pos, vel, jnp.array([100.0, -100.0, 100.0]), p)
        assert float(jnp.linalg.norm(vel - prev)) <= p.accel_max * p.dt * (1 + 1e-5)
        prev = vel
    np.testing.assert_allclose(vel, [10.0, -10.0, 1.0], atol=1e-5)
    for _ in range(200):
        pos, vel = uav_step(pos, vel, jnp.array([0.0, 0.0, -100.0]), p)
    assert float(vel[2]) >= -3.0 - 1e-6 and float(pos[2]) >= 0.0


def test_env_rollout_matches_numpy_reference(key):
    """Whole env, 3-D actions, linear platform bouncing off the walls, no noise."""
    env = UAVLanding(action_dims=3, trajectory="linear", linear_speed=(5.0, 5.0), max_steps=1000)
    state = env.reset_with(key, episode())
    actions = jax.random.uniform(jax.random.key(3), (600, 3), minval=-1.0, maxval=1.0)
    steps = jax.jit(lambda s, a: run(env, s, a))(state, actions)
    p = env.params
    pos, vel = np.asarray(state.pipeline_state.uav_pos, np.float64), np.zeros(3)
    uav = []
    for a in np.asarray(actions, np.float64):
        low, high = p.vz_up_limits
        command = np.array([a[0] * 10, a[1] * 10, low + (a[2] + 1) / 2 * (high - low)])
        pos, vel = numpy_uav_step(pos, vel, command, p)
        if pos[2] <= 0:
            break
        uav.append(pos)
    uav = np.array(uav)
    np.testing.assert_allclose(np.asarray(steps.pipeline_state.uav_pos)[: len(uav)], uav, atol=2e-3)
    sim0 = state.pipeline_state
    start = np.asarray(sim0.plat_pos[:2], np.float64), np.asarray(sim0.plat_vel[:2], np.float64)
    platform = numpy_linear_platform(*start, 600, p)
    np.testing.assert_allclose(np.asarray(steps.pipeline_state.plat_pos)[:, :2], platform, atol=2e-3)
    # 600 steps at 5 m/s cover 150 m: the platform must have bounced off a wall.
    assert np.any(np.diff(np.sign(np.diff(platform, axis=0)), axis=0) != 0)
