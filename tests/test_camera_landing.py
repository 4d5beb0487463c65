"""Landing with a downward camera: the filter that reads the platform relative to the UAV (the GPS's
error cancels; each source's own sigma), the "camera" vertical (descend while seen and centred, climb
to search, commit the last metres on the estimate) and the centring gain under the actor."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode
from uavland_jax import EnvParams, UAVLanding
from uavland_jax.control import KalmanConfig, pid_kf_controller
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.control.kalman import noise_std_estimate
from uavland_jax.env import landing_rules
from uavland_jax.env.landing_rules import camera_commit, camera_vz

SENSORS = EnvParams(action_dims=3, own_pos_std=1.0, own_vel_std=0.1, camera_fov_deg=90.0, camera_angle_std=0.01,
                    init_offset_max=1.0)
RELATIVE = KalmanConfig(relative=True)


def tracked(params, kalman, n=64, steps=400):
    """pid-kf tracking a linear platform (altitude held) with `kalman` and the camera vertical, n episodes:
    the filter's final sigma estimates and, per step, its relative position's error and the in-view flag."""
    env = UAVLanding(params)
    controller = pid_kf_controller(env, kalman, vertical="camera")

    def one(key):
        state = env.reset_with(key, episode(trajectory=0, task=1))

        def body(carry, _):
            state, inner = carry
            inner, action = controller.act(inner, state.obs)
            state = env.step(state, action)
            sim, mean = state.pipeline_state, inner[2].belief.mean
            error = (mean[6:9] - mean[0:3]) - (sim.plat_pos - sim.uav_pos)
            return (state, inner), dict(error=error, in_view=state.metrics["in_view"])

        carry = (state, controller.init(state.obs, state.pipeline_state.episode))
        (_, inner), records = jax.lax.scan(body, carry, None, steps)
        return noise_std_estimate(inner[2].belief), records

    return jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(0), n))


@pytest.fixture(scope="module")
def relative_and_apart():
    return tracked(SENSORS, RELATIVE), tracked(SENSORS, KalmanConfig(hold_per_source=True))


@pytest.mark.slow  # a long rollout's statistics (with the next test)
def test_the_relative_filter_cancels_the_gps_error(relative_and_apart):
    """GPS of 1 m in both readings: the platform placed from the UAV's estimate by the camera's fix is
    known relative to the UAV to the camera's accuracy, not the GPS's (measured 0.06 against 0.28 m)."""
    (_, relative), (_, apart) = relative_and_apart
    assert float(np.mean(relative["in_view"])) > 0.99 and float(np.mean(apart["in_view"])) > 0.99
    rms = [float(np.sqrt(np.mean(np.asarray(r["error"])[:, 100:, :2] ** 2))) for r in (relative, apart)]
    assert rms[0] < 0.1 < 0.2 < rms[1], rms


@pytest.mark.slow  # the same rollouts
def test_each_source_has_its_own_sigma_estimate(relative_and_apart):
    """Own position 1 m, own velocity 0.1 m/s, the camera's 0.01 rad and its velocity's sqrt(2) / dt times
    that, per metre of range, each within 20 % over 400 steps (the inflated design's innovations leave the
    velocity's 14 % high here), never told any of them."""
    (sigma, _), _ = relative_and_apart
    truth = np.array([1.0, 0.1, 0.01, 0.01 * np.sqrt(2) / SENSORS.dt])
    np.testing.assert_allclose(np.asarray(sigma).mean(0), truth, rtol=0.2)


@pytest.mark.parametrize("height, dist, unseen, vz", [
    (4.0, 1.0, 0, -2.0),  # seen and centred (1 < 0.4 x 4): Table 2's half the height a second
    (4.0, 2.0, 0, 0.0),  # seen off-centre: the altitude held
    (4.0, 1.0, 6, 1.0),  # lost: a climb at the climb limit, a wider view
    (10.5, 1.0, 6, 0.0),  # ... up to twice the start altitude
    (1.5, 0.5, 20, -2.5),  # committed: below 1.6 m, within land_dist, seen within 20 steps
    (1.5, 0.5, 21, 1.0),  # lost too long ago: searching
    (1.7, 0.5, 0, -0.85),  # above the commit height: Table 2
])
def test_the_camera_vertical_on_hand_placed_cases(height, dist, unseen, vz):
    got = camera_vz(jnp.float32(height), jnp.float32(dist), jnp.int32(unseen), EnvParams())
    np.testing.assert_allclose(float(got), vz, rtol=1e-6)


def test_the_committed_descent_flies_the_estimate():
    """Committed, the horizontal command is the platform's estimated velocity plus COMMIT_GAIN times the
    estimated offset, whatever the actor says; above the commit height, the actor's plus the centring term."""
    policy = HybridStrategy(EnvParams(action_dims=3), kalman=RELATIVE, vertical="camera", centring_gain=4.0,
                            vertical_priority=False)
    belief = policy.perceive_first(jnp.zeros(12))
    # The UAV 1 m up, the platform 0.36 m off at (0.3, -0.2) moving at (2, 1) m/s.
    mean = jnp.zeros(12).at[2].set(1.0).at[6:8].set(jnp.array([0.3, -0.2])).at[9:11].set(jnp.array([2.0, 1.0]))
    belief = belief.replace(belief=belief.belief.replace(mean=mean))
    assert bool(camera_commit(jnp.float32(1.0), jnp.float32(0.36), belief.unseen, policy.params))
    command = policy.command(jnp.array([-1.0, -1.0]), belief, jnp.int32(0))
    gain = landing_rules.COMMIT_GAIN
    np.testing.assert_allclose(command[:2], [2.0 + gain * 0.3, 1.0 - gain * 0.2], rtol=1e-5)
    np.testing.assert_allclose(command[2], -landing_rules.COMMIT_SPEED)
    high = belief.replace(belief=belief.belief.replace(mean=mean.at[2].set(3.0)))
    command = policy.command(jnp.array([0.1, 0.0]), high, jnp.int32(0))
    np.testing.assert_allclose(command[:2], [1.0 + 4.0 * 0.3, -4.0 * 0.2], rtol=1e-5)
    stored = policy.executed_action(command, high, jnp.int32(0))
    np.testing.assert_allclose(stored, [0.1, 0.0], atol=1e-6)  # the actor's, stored


def test_the_sighting_counts_the_steps_since_the_platform_changed():
    policy = HybridStrategy(EnvParams(action_dims=3), kalman=RELATIVE, vertical="camera")
    obs = jnp.zeros(12).at[2].set(5.0)
    belief = policy.perceive_first(obs)
    counts = []
    for platform_moved in (False, False, True, False):
        obs = obs.at[0].add(0.01)  # the UAV's own readings come every step
        obs = obs.at[6].add(0.05) if platform_moved else obs
        belief = policy.perceive(belief, jnp.zeros(3), obs)
        counts.append(int(belief.unseen))
    assert counts == [1, 2, 0, 1]


@pytest.mark.parametrize("name", ["pid-kf", "hybrid"])
def test_commands_do_not_depend_on_the_cameras_settings(name):
    """A controller with the camera's filter and vertical built for an env whose camera (its deck's board
    too), GPS and platform noise differ gives bit-identical commands on the same readings."""
    env = UAVLanding(SENSORS)
    state = env.reset_with(jax.random.key(3), episode(trajectory=1))
    readings = [state.obs]
    for step in range(60):
        state = env.step(state, env.velocity_to_action(jnp.array([0.5, -0.3, -0.4])))
        readings.append(state.obs)
    readings = jnp.stack(readings)
    actor = lambda x: jnp.tanh(x[:2] - 0.3 * x[3:5])  # noqa: E731  (any fixed function of the input)
    make = {"pid-kf": lambda env: pid_kf_controller(env, RELATIVE, vertical="camera"),
            "hybrid": lambda env: hybrid_controller(env, HybridStrategy(env.params, kalman=RELATIVE, vertical="camera",
                                                                        centring_gain=4.0), actor)}[name]

    def commands(params):
        controller = make(UAVLanding(params))
        first = controller.init(readings[0], episode(trajectory=1))
        return np.asarray(jax.jit(lambda: jax.lax.scan(controller.act, first, readings[1:])[1])())

    base = commands(SENSORS)
    other = commands(SENSORS.replace(camera_fov_deg=60.0, camera_angle_std=0.003, own_pos_std=2.5,
                                 own_vel_std=0.3, camera_range=12.0, camera_pad_radius=0.8, noise_std=2.0))
    np.testing.assert_array_equal(other, base)
    assert np.isfinite(base).all() and np.ptp(base, axis=0).max() > 0


def test_bad_settings_are_one_line_each():
    with pytest.raises(ValueError, match="centring_gain must be >= 0"):
        HybridStrategy(EnvParams(), centring_gain=-1.0)
    with pytest.raises(ValueError, match="vertical must be one of"):
        HybridStrategy(EnvParams(), vertical="cameras")
