"""Wind, gusts and the attitude plant: their physics against their documented parameters, wind 0
as the windless env bit for bit, and the filter's disturbance estimate."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode, run
from uavland_jax.control.kalman import KalmanConfig, kalman_init, kalman_step
from uavland_jax.env import PAPER_TRAJECTORIES, EnvParams, UAVLanding
from uavland_jax.env.dynamics import GRAVITY, gust_law, lag_gain
from uavland_jax.env.params import TRACKING
from uavland_jax.evaluation.protocols import Condition, Evaluator

MIX = dict(trajectory=PAPER_TRAJECTORIES, noise_std=(0.0, 2.0), window_len=(0, 40), dropout_prob=0.1)


def hover(env, ep, steps, key=jax.random.key(0), action=(0.0, 0.0, 0.0)):
    """`steps` steps of a tracking episode (altitude held) with a constant action."""
    actions = jnp.broadcast_to(jnp.asarray(action, jnp.float32), (steps, 3))
    return jax.jit(lambda k: run(env, env.reset_with(k, ep), actions))(key)


@pytest.mark.nightly
def test_wind_zero_is_the_windless_env_bit_for_bit():
    """A windy env's episodes drawn at wind 0 step exactly as the windless env's."""
    calm, windy = UAVLanding(**MIX), UAVLanding(**MIX, wind_speed=(0.0, 4.0))
    keys = jax.random.split(jax.random.key(3), 32)
    calm_episodes = jax.vmap(lambda k: calm.reset(k).pipeline_state.episode)(keys)
    actions = jax.random.uniform(jax.random.key(4), (300, 32, 2), minval=-1, maxval=1)

    def roll(env):
        def body(states, a):
            states = jax.vmap(env.step)(states, a)
            return states, states
        return jax.jit(lambda: jax.lax.scan(body, jax.vmap(env.reset_with)(keys, calm_episodes), actions)[1])()

    chex.assert_trees_all_equal(roll(calm), roll(windy))


@pytest.mark.slow
def test_windy_env_draws_the_mix_and_moves_the_uav():
    env = UAVLanding(**MIX, wind_speed=(0.0, 2.0, 6.0))
    episodes = jax.vmap(lambda k: env.reset(k).pipeline_state.episode)(jax.random.split(jax.random.key(5), 3000))
    speed = np.linalg.norm(np.asarray(episodes.wind), axis=-1)
    for s in (0.0, 2.0, 6.0):
        assert 0.3 < np.isclose(speed, s, atol=1e-5).mean() < 0.37
    heading = np.arctan2(*np.asarray(episodes.wind)[speed > 0][:, ::-1].T)
    assert np.histogram(heading, bins=4, range=(-np.pi, np.pi))[0].min() > 400  # uniform heading
    np.testing.assert_allclose(np.asarray(episodes.gust_std), env.params.gust_intensity * speed, rtol=1e-6)


@pytest.mark.parametrize("plant", ["point_mass", "attitude"])
def test_steady_wind_with_zero_command_drifts_to_the_documented_terminal_velocity(plant):
    """dynamics.py: with command c the velocity settles at c + drag_coeff * w / lag_gain."""
    env = UAVLanding(action_dims=3, plant=plant, wind_speed=4.0, gust_intensity=0.0)
    wind = jnp.array([3.0, -2.0])  # 3.6 m/s
    states = hover(env, episode(task=TRACKING, wind=wind), 200)
    terminal = env.params.drag_coeff * np.asarray(wind) / float(lag_gain(env.params))
    np.testing.assert_allclose(np.asarray(states.pipeline_state.uav_vel[-1, :2]), terminal, atol=1e-4)
    assert np.abs(np.asarray(states.pipeline_state.uav_vel[:, 2])).max() < 1e-5  # no vertical wind


def test_gusts_have_their_std_and_correlation_time():
    """A long rollout of many envs: the gusts' std within 10 % of gust_intensity * speed, and the
    correlation time (the lag where the autocorrelation falls to 1/e) within 10 % of
    gust_length / speed (a short length here, so that 4000 steps hold many correlation times)."""
    speed, length = 5.0, 5.0
    env = UAVLanding(action_dims=3, task="tracking", wind_speed=speed, gust_length=length, max_steps=10_000)
    n, steps = 64, 4000

    def roll(keys):
        def body(states, _):
            states = jax.vmap(env.step)(states, jnp.zeros((n, 3)))
            return states, states.pipeline_state.gust
        return jax.lax.scan(body, jax.vmap(env.reset)(keys), None, steps)[1]

    gust = np.asarray(jax.jit(roll)(jax.random.split(jax.random.key(6), n)))  # (steps, n, 2)
    std, tau = env.params.gust_intensity * speed, length / speed
    assert abs(gust.std() / std - 1) < 0.1
    lag = int(round(tau / env.params.dt))
    measured_tau = -lag * env.params.dt / np.log(np.mean(gust[lag:] * gust[:-lag]) / np.mean(gust * gust))
    assert abs(measured_tau / tau - 1) < 0.1
    one_step = np.mean(gust[1:] * gust[:-1]) / np.mean(gust * gust)
    assert abs(one_step - np.exp(-env.params.dt / tau)) < 0.01
    gust_std, gust_tau = gust_law(jnp.float32(4.0), EnvParams())  # the defaults: Dryden's at 5 m
    assert float(gust_std) == pytest.approx(0.8) and float(gust_tau) == pytest.approx(36.6 / 4)


def test_attitude_plant_step_response_follows_its_time_constant_and_tilt_limit():
    """A full-speed step: the tilt rises as tilt_max (1 - exp(-t / attitude_tau)), exactly
    discretised, and the horizontal acceleration is g tan(tilt) while the altitude is held."""
    env = UAVLanding(action_dims=3, plant="attitude")
    p = env.params
    states = hover(env, episode(task=TRACKING), 12, action=(1.0, 0.0, 0.0))
    tilt = np.asarray(states.pipeline_state.tilt)
    n = np.arange(1, 13)
    expected = np.deg2rad(p.tilt_max_deg) * (1 - np.exp(-n * p.dt / p.attitude_tau))
    np.testing.assert_allclose(tilt[:, 0], expected, rtol=1e-5)
    assert np.all(tilt[:, 1] == 0) and tilt[:, 0].max() <= np.deg2rad(p.tilt_max_deg)
    vx = np.concatenate([[0.0], np.asarray(states.pipeline_state.uav_vel[:, 0])])
    np.testing.assert_allclose(np.diff(vx) / p.dt, GRAVITY * np.tan(tilt[:, 0]), rtol=1e-4)
    # 63 % of the final tilt after one time constant (3 steps here).
    assert tilt[round(p.attitude_tau / p.dt) - 1, 0] == pytest.approx(np.deg2rad(p.tilt_max_deg) * (1 - np.exp(-1)))


def test_attitude_plant_bounds_the_thrust():
    """A full-power climb with a full tilt asks for more thrust than thrust_max_g gives."""
    env = UAVLanding(action_dims=3, plant="attitude", thrust_max_g=1.2)
    states = hover(env, episode(task=0), 10, action=(1.0, 0.0, 1.0))
    tilt = np.asarray(states.pipeline_state.tilt[:, 0])
    accel = np.diff(np.concatenate([np.zeros((1, 3)), np.asarray(states.pipeline_state.uav_vel)]), axis=0) / 0.05
    thrust = np.sqrt(accel[:, 0] ** 2 + (accel[:, 2] + GRAVITY) ** 2)
    assert thrust.max() <= 1.2 * GRAVITY * (1 + 1e-5) and thrust.max() >= 1.2 * GRAVITY * (1 - 1e-3)
    np.testing.assert_allclose(accel[:, 0] / (accel[:, 2] + GRAVITY), np.tan(tilt), rtol=1e-4)


def test_command_delay_shifts_the_response():
    params = dict(action_dims=3, trajectory="linear")
    now = hover(UAVLanding(**params), episode(task=TRACKING), 20, action=(0.5, -0.2, 0.0))
    late = hover(UAVLanding(**params, command_delay=3), episode(task=TRACKING), 20, action=(0.5, -0.2, 0.0))
    np.testing.assert_array_equal(np.asarray(late.pipeline_state.uav_vel[:3]), 0.0)
    np.testing.assert_allclose(np.asarray(late.pipeline_state.uav_vel[3:]),
                               np.asarray(now.pipeline_state.uav_vel[:-3]), atol=1e-6)


@pytest.mark.parametrize("sigma", [0.0, 1.0])
def test_filter_estimates_the_winds_push_from_the_readings_alone(sigma):
    """Hovering (zero commands) in a steady wind: the filter's disturbance converges to the push
    drag_coeff * w; the filter is never told the wind."""
    env = UAVLanding(action_dims=3, wind_speed=4.0, gust_intensity=0.0)
    wind = jnp.array([-2.0, 3.0])
    obs = hover(env, episode(task=TRACKING, noise_std=sigma, wind=wind), 400, key=jax.random.key(8)).obs
    first = env.reset_with(jax.random.key(8), episode(task=TRACKING, noise_std=sigma, wind=wind)).obs

    def estimates(config):
        def body(belief, o):
            belief = kalman_step(belief, jnp.zeros(3), o, env.params, config)
            return belief, belief.disturbance
        return np.asarray(jax.lax.scan(body, kalman_init(first, env.params, config), obs)[1])

    estimate = estimates(KalmanConfig(disturbance_std=0.3))
    push = env.params.drag_coeff * np.asarray(wind)
    assert np.abs(estimate[-100:].mean(0) - push).max() < (0.03 if sigma == 0 else 0.15)
    assert np.all(estimates(KalmanConfig()) == 0)  # not estimated unless configured


@pytest.mark.slow
def test_evaluator_wind_zero_condition_matches_the_windless_one():
    from uavland_jax.control import pid_kf_controller
    calm = Evaluator({"pid-kf": pid_kf_controller}, 8, trajectories=("linear", "random2"))
    windy = Evaluator({"pid-kf": pid_kf_controller}, 8, trajectories=("linear", "random2"), windy=True)
    a, _ = calm.run("pid-kf", Condition("landing", 1.0, 20))
    b, _ = windy.run("pid-kf", Condition("landing", 1.0, 20, wind_speed=0.0))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    c, _ = windy.run("pid-kf", Condition("landing", 1.0, 20, wind_speed=6.0))
    assert not np.array_equal(a["steps"], c["steps"])
    with pytest.raises(ValueError, match="windy"):
        calm.run("pid-kf", Condition("landing", 1.0, 20, wind_speed=2.0))


@pytest.mark.parametrize("bad, message", [
    (dict(wind_speed=-1.0), "wind_speed"), (dict(wind_speed=float("nan")), "wind_speed"),
    (dict(gust_length=0.0), "gust_length"), (dict(plant="rotor"), "plant"), (dict(tilt_max_deg=95.0), "tilt_max_deg"),
    (dict(thrust_max_g=0.9), "thrust_max_g"), (dict(command_delay=-1), "command_delay"),
])
def test_bad_disturbance_settings_are_one_clear_error(bad, message):
    with pytest.raises(ValueError, match=message):
        EnvParams(**bad)
