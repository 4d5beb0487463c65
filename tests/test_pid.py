import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode
from uavland_jax.control import TABLE_A1, gains_table, pid_controller
from uavland_jax.env import UAVLanding
from uavland_jax.evaluation.metrics import episode_metrics
from uavland_jax.rollout import record_everything, rollout


def straight_line(n):
    """n episodes of the env's first trajectory (the Fig. 10 setting with linear_speed 3 m/s)."""
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), episode())


OPEN_FIELD = dict(arena_size=(2000.0, 2000.0), spawn_margin=100.0)  # no wall within the episode


@pytest.mark.slow
def test_pid_follows_a_3mps_straight_line_within_the_landing_radius():
    env = UAVLanding(task="tracking", trajectory="linear", linear_speed=(3.0, 3.0), **OPEN_FIELD)
    records = rollout(env, pid_controller(env), jax.random.key(0), 64, 600, straight_line(64), record_everything)
    dist = np.asarray(records["dist"])
    assert dist[200:].max() < env.params.land_dist  # after 10 s, always inside 0.8 m


@pytest.mark.slow  # 11-22 s on 2 cores: the default tier keeps its margin under 5 minutes
def test_literal_reading_lags_by_v_over_ki():
    """Documents why we add feed-forward: the literal law trails at v / kI = 3 / 3.5 m."""
    env = UAVLanding(task="tracking", trajectory="linear", linear_speed=(3.0, 3.0), **OPEN_FIELD)
    controller = pid_controller(env, feedforward=False)
    records = rollout(env, controller, jax.random.key(0), 16, 600, straight_line(16))
    lag = np.asarray(records["dist"])[300:]  # steady state
    np.testing.assert_allclose(np.median(lag), 3.0 / TABLE_A1["linear"][2], rtol=0.05)


@pytest.mark.slow
def test_pid_lands_on_the_straight_line_at_sigma_0():
    env = UAVLanding(trajectory="linear", linear_speed=(3.0, 3.0))
    m = episode_metrics(rollout(env, pid_controller(env), jax.random.key(1), 200, 600, straight_line(200)))
    assert float(m["landed"].mean()) > 0.95


def test_gains_follow_table_a1_per_trajectory():
    table = gains_table(("random1", "linear", "my_own"))
    np.testing.assert_allclose(table.kp, [2.5, 5.0, 5.0])
    np.testing.assert_allclose(table.kd, [5.0, 3.0, 3.0])
    np.testing.assert_allclose(table.ki, [0.3, 3.5, 3.5])


@pytest.mark.slow
@pytest.mark.parametrize("action_dims", [2, 3])
def test_pid_actions_are_finite_under_noise_and_dropout(action_dims):
    env = UAVLanding(action_dims=action_dims, trajectory=("linear", "random2"), noise_std=4.0, dropout_prob=0.3)
    records = rollout(env, pid_controller(env), jax.random.key(2), 32, 200, record=record_everything)
    assert bool(jnp.all(jnp.isfinite(records["action"]))) and bool(jnp.all(jnp.abs(records["action"]) <= 1))


@pytest.mark.slow
def test_default_derivative_filter_does_not_ring():
    """At sigma 0 on a linear platform the UAV's acceleration stays small (no Nyquist ringing)."""
    env = UAVLanding(task="tracking", trajectory="linear", linear_speed=(3.0, 3.0), **OPEN_FIELD)
    records = rollout(env, pid_controller(env), jax.random.key(0), 16, 600, straight_line(16), record_everything)
    accel = np.abs(np.diff(np.asarray(records["uav_vel"])[300:, :, :2], axis=0)) / env.params.dt
    assert accel.mean() < 0.5


def test_the_pids_row_for_other_trajectories_is_chosen_and_checked():
    linear, other = gains_table(("linear", "figure8")), gains_table(("linear", "figure8"), "random1")
    assert float(linear.kp[1]) == float(linear.kp[0]) == 5.0 and float(other.kp[1]) == 2.5
    with pytest.raises(ValueError, match="Table A1"):
        gains_table(("figure8",), "figure8")
