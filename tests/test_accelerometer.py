"""The accelerometer and the sensors' slow biases (env/sensors.py), and the filter that measures its
disturbance with the accelerometer (control/kalman.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode
from uavland_jax import EnvParams, UAVLanding
from uavland_jax.control import KalmanConfig, pid_controller, pid_kf_controller
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.control.kalman import kalman_init, kalman_step, push_estimate
from uavland_jax.env import random
from uavland_jax.env.sensors import bias_randoms, sensor_bias
from uavland_jax.env.uav_landing import _bias
from uavland_jax.rollout import rollout

IMU = KalmanConfig(disturbance_std=1.0, accelerometer=True)


def flown(params, n, steps, seed=0, command=(0.6, -0.4, 0.0), **ep):
    """The states of n envs after each of `steps` steps of `command` (m/s), stacked (n, steps, ...)."""
    env = UAVLanding(params.replace(action_dims=3))
    action = env.velocity_to_action(jnp.asarray(command, jnp.float32))

    def one(key):
        first = env.reset_with(key, episode(**ep))

        def body(state, _):
            state = env.step(state, action)
            return state, state

        return jax.lax.scan(body, first, None, steps)[1]

    return jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(seed), n))


def test_the_accelerometer_reads_the_steps_mean_acceleration():
    """Noiseless, it reads the step's velocity change over dt (wind's push included), after the 12
    values, which are bit for bit those of the env without it."""
    params = EnvParams(wind_speed=4.0, noise_std=1.0)
    states = flown(params.replace(accel_std=0.0), 4, 30, wind=(3.0, 1.0), gust_std=0.8, noise_std=1.0)
    plain = flown(params, 4, 30, wind=(3.0, 1.0), gust_std=0.8, noise_std=1.0)
    assert states.obs.shape[-1] == 15 and plain.obs.shape[-1] == 12
    np.testing.assert_array_equal(np.asarray(states.obs[..., :12]), np.asarray(plain.obs))
    velocity = np.asarray(states.pipeline_state.uav_vel)
    np.testing.assert_allclose(np.asarray(states.obs[:, 1:, 12:]), np.diff(velocity, axis=1) / params.dt, atol=1e-4)
    assert np.abs(np.diff(velocity[..., :2], axis=1)).max() > 0.01  # the command and the gusts move it


@pytest.mark.slow  # a long rollout's statistics
def test_the_accelerometers_noise_and_the_biases_statistics():
    """The noise's sigma (within 10 % over 28 500 readings), and each bias's stationary sigma (within
    10 %) and autocorrelation exp(-lag / tau) over 4000 episodes' draws."""
    params = EnvParams(accel_std=0.05)
    states = flown(params, 500, 20)
    truth = np.diff(np.asarray(states.pipeline_state.uav_vel), axis=1) / params.dt
    noise = (np.asarray(states.obs[:, 1:, 12:]) - truth).reshape(-1, 3)
    np.testing.assert_allclose(noise.std(axis=0), 0.05, rtol=0.1)
    tau = 0.5  # s, short enough to see it decay within an episode
    biased = EnvParams(accel_std=0.0, accel_bias_std=0.2, own_pos_bias_std=0.5, bias_tau=tau)
    draws = jax.vmap(lambda seed: random.uniforms(seed, 0, bias_randoms(biased)))(jnp.arange(4000, dtype=jnp.uint32))
    bias = np.asarray(jax.vmap(lambda u: jax.vmap(lambda k: sensor_bias(u, k, biased))(jnp.arange(21)))(draws))
    sigma = np.repeat([0.5, 0.2], 3)
    for t in (0, 10, 20):
        np.testing.assert_allclose(bias[:, t].std(axis=0), sigma, rtol=0.1)
    for lag in (1, 10, 20):  # steps of 0.05 s
        corr = (bias[:, 0] * bias[:, lag]).mean(axis=0) / sigma**2
        np.testing.assert_allclose(corr, np.exp(-lag * params.dt / tau), atol=0.06)
    # and these are the biases the env's readings carry: the GPS's on the UAV's position, the accelerometer's
    exact_gps = biased.replace(own_pos_std=0.0)
    states = flown(exact_gps, 64, 5)
    sim = states.pipeline_state
    truth = np.concatenate([np.asarray(sim.uav_pos[:, 1:]), np.diff(np.asarray(sim.uav_vel), axis=1) / params.dt], -1)
    carried = np.asarray(states.obs[:, 1:, [0, 1, 2, 12, 13, 14]]) - truth
    drawn = jax.vmap(jax.vmap(lambda seed, step: _bias(seed, step, exact_gps)))(sim.seed, sim.step)
    np.testing.assert_allclose(carried, np.asarray(drawn)[:, 1:], atol=1e-4)
    assert np.abs(carried).max() > 0.1


@pytest.mark.slow  # a long rollout's statistics
def test_the_gps_bias_moves_both_positions_with_a_camera():
    """The camera's fix is placed from the UAV's own reading: the GPS's bias cancels in the relative
    position that the controllers fly by."""
    camera = EnvParams(own_pos_std=0.5, own_vel_std=0.1, camera_fov_deg=170.0)
    biased, plain = flown(camera.replace(own_pos_bias_std=2.0), 8, 20), flown(camera, 8, 20)
    shift = np.asarray(biased.obs[..., 0:3] - plain.obs[..., 0:3])
    assert np.abs(shift).max() > 0.5 and np.abs(np.diff(shift, axis=1)).max() < 0.05  # slow: 1 s knots of 300 s
    np.testing.assert_allclose(np.asarray(biased.obs[..., 6:9] - plain.obs[..., 6:9]), shift, atol=1e-5)


@pytest.mark.slow  # long rollouts
@pytest.mark.parametrize("sigma, offset", [(0.0, 0.0), (2.0, 0.3)])
def test_the_filter_measures_a_steady_push_with_the_accelerometer(sigma, offset):
    """In steady 3.6 m/s wind (no gusts), 1 s in: the accelerometer's filter knows the push within
    0.05 m/s^2 (median of 64 episodes), its own offset (0.3 m/s^2 per axis, read at rest) apart;
    from the velocity readings alone at sigma 2, not within 1."""
    params = EnvParams(action_dims=3, accel_std=0.007, accel_bias_std=offset, bias_tau=1e6, wind_speed=4.0,
                       task="tracking")
    env, push = UAVLanding(params), params.drag_coeff * np.array([3.0, -2.0])

    def error(config):
        def one(key):
            state = env.reset_with(key, episode(noise_std=sigma, task=1, wind=(3.0, -2.0)))
            command = jnp.array([0.5, 0.0, 0.0])

            def body(carry, _):
                state, belief = carry
                state = env.step(state, env.velocity_to_action(command))
                return (state, kalman_step(belief, command, state.obs, params, config)), None

            belief = jax.lax.scan(body, (state, kalman_init(state.obs, params, config)), None, 20)[0][1]
            return push_estimate(belief)

        estimate = jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(3), 64))
        return np.median(np.linalg.norm(np.asarray(estimate) - push, axis=-1))

    assert error(IMU) < 0.05
    if sigma:
        assert error(KalmanConfig(disturbance_std=1.0)) > 1.0


@pytest.fixture(scope="module")
def imu_readings():
    """One noisy, windy landing episode's 15 readings, flown by the PID."""
    env = UAVLanding(EnvParams(action_dims=3, accel_std=0.007, accel_bias_std=0.05, wind_speed=4.0))
    ep = episode(trajectory=1, noise_std=2.0, window_len=30, window_start=20, wind=(2.0, 3.0), gust_std=0.8)
    records = rollout(env, pid_controller(env), jax.random.key(0), 1, 100, jax.tree.map(lambda x: x[None], ep),
                      record=lambda s, a: dict(obs=s.obs))
    return records["obs"][:, 0]


@pytest.mark.parametrize("name", ["pid-kf", "hybrid"])
def test_commands_do_not_depend_on_the_accelerometers_or_the_gpss_settings(name, imu_readings):
    """A controller built for an env whose accelerometer, biases and wind differ gives bit-identical
    commands on the same readings."""
    actor = lambda x: jnp.tanh(x[:2] - 0.3 * x[3:5])  # noqa: E731  (any fixed function of the input)
    make = {"pid-kf": lambda env: pid_kf_controller(env, IMU),
            "hybrid": lambda env: hybrid_controller(env, HybridStrategy(env.params, kalman=IMU), actor)}[name]

    def commands(params):
        controller = make(UAVLanding(params))
        ep = episode(trajectory=1)
        return np.asarray(jax.jit(lambda: jax.lax.scan(controller.act, controller.init(imu_readings[0], ep),
                                                       imu_readings[1:])[1])())

    base = commands(EnvParams(action_dims=3, accel_std=0.007))
    other = commands(EnvParams(action_dims=3, accel_std=0.5, accel_bias_std=0.3, own_pos_bias_std=2.0, bias_tau=9.0,
                               wind_speed=6.0, own_pos_std=1.0, own_vel_std=0.1))
    np.testing.assert_array_equal(other, base)
    assert np.isfinite(base).all() and np.ptp(base, axis=0).max() > 0


def test_bad_settings_are_one_line_each():
    with pytest.raises(ValueError, match="accel_bias_std needs an accelerometer"):
        EnvParams(accel_bias_std=0.1)
    with pytest.raises(ValueError, match="bias_tau must be positive"):
        EnvParams(bias_tau=0.0)
    with pytest.raises(ValueError, match="an accelerometer .accel_std. needs latency_steps = 0"):
        EnvParams(accel_std=0.01, latency_steps=2)
    with pytest.raises(ValueError, match="set disturbance_std"):
        KalmanConfig(accelerometer=True)
    with pytest.raises(ValueError, match="needs one in the observation"):
        pid_kf_controller(UAVLanding(EnvParams(action_dims=3)), IMU).init(jnp.zeros(12), episode())
