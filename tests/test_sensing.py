"""Sensors per source: the UAV's own state with GPS-like sigmas, the platform through a downward
camera (its cone, range and range-proportional noise; held out of view), and the filter that
judges each source's hold apart."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode, truth
from uavland_jax.control.kalman import KalmanConfig, kalman_correct, kalman_init, kalman_predict
from uavland_jax.env import EnvParams, UAVLanding
from uavland_jax.env.sensors import in_view

CAMERA = dict(camera_fov_deg=60.0, camera_range=8.0, camera_angle_std=0.01)


@pytest.mark.parametrize("platform, seen", [
    ((2.88, 0.0, 0.0), True),  # 5 m below, the 60-degree cone's edge is 5 tan 30 = 2.887 m out
    ((2.89, 0.0, 0.0), False),
    ((0.0, -2.88, 0.0), True),
    ((2.05, 2.05, 0.0), False),  # 2.90 m out diagonally
    ((0.0, 0.0, 5.5), False),  # above the UAV
])
def test_the_cone_at_its_edge(platform, seen):
    params = EnvParams(**CAMERA)
    assert bool(in_view(jnp.array([0.0, 0.0, 5.0]), jnp.array(platform), params)) is seen


@pytest.mark.parametrize("uav, platform, seen", [
    ((0.0, 0.0, 5.0), (3.68, 0.0, 0.0), True),  # the cone's edge 2.887 m out, the deck's 0.8 m beyond it
    ((0.0, 0.0, 5.0), (3.69, 0.0, 0.0), False),
    ((0.0, 0.0, 5.0), (2.6, 2.6, 0.0), True),  # 3.68 m out diagonally
    ((0.0, 0.0, 0.01), (0.79, 0.0, 0.0), True),  # at touchdown the cone is a point, the deck reaches 0.8 m
    ((0.0, 0.0, 0.01), (0.81, 0.0, 0.0), False),
    ((0.0, 0.0, 5.0), (0.5, 0.0, 5.0), False),  # level with the UAV: nothing below it to see
])
def test_the_deck_seen_by_its_extent_at_its_edge(uav, platform, seen):
    params = EnvParams(**CAMERA, camera_pad_radius=0.8)
    assert bool(in_view(jnp.array(uav), jnp.array(platform), params)) is seen


def test_the_range_at_its_edge():
    params = EnvParams(**CAMERA)
    uav = jnp.array([0.0, 0.0, 7.99])
    assert bool(in_view(uav, jnp.zeros(3), params))
    assert not bool(in_view(uav + jnp.array([0.0, 0.0, 0.02]), jnp.zeros(3), params))


@pytest.mark.slow  # a long rollout's statistics
def test_own_state_sigmas_and_the_cameras_noise_as_stated(key):
    """Over 20 000 episodes' first readings: GPS position and velocity with their own sigmas, the
    platform's relative position with camera_angle_std times the range, its velocity sqrt(2) / dt
    times that; the paper's sigma no longer reaches any value."""
    env = UAVLanding(noise_std=3.0, own_pos_std=1.0, own_vel_std=0.1, **CAMERA)
    states = jax.vmap(env.reset)(jax.random.split(key, 20_000))
    obs, true = np.asarray(states.obs), np.asarray(truth(states.pipeline_state))
    err = obs - true
    np.testing.assert_allclose(err[:, 0:3].std(0), 1.0, rtol=0.1)
    np.testing.assert_allclose(err[:, 3:6].std(0), 0.1, rtol=0.1)
    relative_err = (obs[:, 6:12] - obs[:, 0:6]) - (true[:, 6:12] - true[:, 0:6])
    distance = np.linalg.norm(true[:, 6:9] - true[:, 0:3], axis=1, keepdims=True)
    np.testing.assert_allclose((relative_err[:, 0:3] / distance).std(0), 0.01, rtol=0.1)
    np.testing.assert_allclose((relative_err[:, 3:6] / distance).std(0), 0.01 * np.sqrt(2) / env.params.dt, rtol=0.1)


def test_out_of_view_the_platform_is_held_and_the_uav_read(key):
    """A UAV hovering beside a moving platform: while the platform is outside the cone its six
    values repeat bit for bit and the UAV's change; in view both change; the in-view metric says which."""
    env = UAVLanding(trajectory="linear", own_pos_std=0.5, own_vel_std=0.1, init_offset_max=6.0, **CAMERA)
    state = env.reset_with(key, episode(task=1))  # tracking: the height held at 5 m
    step = jax.jit(env.step)
    seen, held = [], []
    for _ in range(60):
        previous = state.obs
        state = step(state, jnp.zeros(2))
        sim = state.pipeline_state
        seen.append(bool(in_view(sim.uav_pos, sim.plat_pos, env.params)))
        assert float(state.metrics["in_view"]) == seen[-1]
        assert not np.array_equal(state.obs[:6], previous[:6])
        held.append(np.array_equal(state.obs[6:], previous[6:]))
    assert held == [not s for s in seen]
    assert any(seen) and not all(seen)  # the episode is one that tests both


def test_the_filter_predicts_a_held_platform_through_and_fuses_the_uav(key):
    params = EnvParams(noise_std=1.0)
    per_source = KalmanConfig(hold_per_source=True)
    state = UAVLanding(params).reset(key)
    kalman = kalman_predict(kalman_init(state.obs, params, per_source), jnp.array([1.0, 0.0, -0.5]), params)
    obs = state.obs.at[:6].add(0.3)  # the UAV's readings fresh, the platform's as before
    split = kalman_correct(kalman, obs, params, per_source)
    whole = kalman_correct(kalman, obs, params, KalmanConfig())  # judged as one: nothing held, all fused
    np.testing.assert_array_equal(split.mean[:6], whole.mean[:6])
    np.testing.assert_array_equal(split.cov[:3], whole.cov[:3])
    np.testing.assert_array_equal(split.mean[6:], kalman.mean[6:])
    np.testing.assert_array_equal(split.cov[3:], kalman.cov[3:])
    assert float(split.noise_count) < float(whole.noise_count)  # the held platform's z taught the noise nothing
    unchanged = kalman_correct(kalman, kalman.last_obs, params, per_source)
    np.testing.assert_array_equal(unchanged.mean, kalman.mean)


def test_the_papers_sensor_is_the_default():
    assert not EnvParams().per_source_sensing
    assert not KalmanConfig().hold_per_source


@pytest.mark.parametrize("bad, message", [
    (dict(own_pos_std=-1.0), "own_pos_std must be None or finite"),
    (dict(own_vel_std=float("nan")), "own_vel_std must be None or finite"),
    (dict(camera_fov_deg=180.0), "camera_fov_deg must be None or in"),
    (dict(camera_range=0.0), "camera_range must be positive"),
    (dict(camera_angle_std=float("inf")), "camera_angle_std must be finite"),
    (dict(camera_fov_deg=60.0, camera_pad_radius=-0.1), "camera_pad_radius must be finite and >= 0"),
    (dict(camera_fov_deg=60.0, camera_pad_radius=float("inf")), "camera_pad_radius must be finite and >= 0"),
    (dict(camera_pad_radius=0.8), "camera_pad_radius needs a camera"),
    (dict(camera_fov_deg=60.0, latency_steps=2), "needs latency_steps = 0"),
])
def test_bad_sensor_settings_say_what_is_wrong(bad, message):
    with pytest.raises(ValueError, match=message):
        EnvParams(**bad)


def test_the_in_view_share_counts_the_live_steps_alone():
    """Four steps after the first reading, the episode ends at the second: seen on one of its two."""
    from uavland_jax.evaluation.metrics import episode_metrics
    from uavland_jax.evaluation.protocols import landing_summary

    steps = 5
    records = {k: jnp.zeros((steps, 1)) for k in ("err_x", "err_y", "tracked", "success", "crash", "platform_invalid",
                                                  "platform_clipped")}
    records.update(done=jnp.array([[0.0], [0.0], [1.0], [0.0], [0.0]]),
                   in_view=jnp.array([[1.0], [1.0], [0.0], [1.0], [1.0]]))
    m = episode_metrics(records)
    np.testing.assert_allclose(m["in_view"], [50.0])
    del records["in_view"]
    assert "in_view" not in episode_metrics(records)  # the paper's sensor: no such share, the summaries as before
    summary = landing_summary({k: np.asarray(v) for k, v in m.items()} | {"window_seen": np.zeros(1, bool)})
    assert summary["in_view"] == 50.0


@pytest.mark.slow
def test_the_sensing_sections_have_a_cell_for_every_setting(tmp_path):
    """eval.py --sensing's library half: both sections, every setting a column with its in-view
    share where it has a camera, its tables and figure; a run trained with a camera is flown with
    the paper's sensor in that column."""
    from uavland_jax.control import pid_controller
    from uavland_jax.evaluation import plots
    from uavland_jax.evaluation.sensing import SECTIONS, SETTINGS, evaluate_sensing, sensing_tables

    trained_with = EnvParams(camera_fov_deg=90.0, camera_range=10.0, own_pos_std=0.5)
    results = evaluate_sensing({"pid": pid_controller}, trained_with, 2, 0, ("linear",))
    for section in SECTIONS:
        columns = results[section]["pid"]["linear"]["0.0"]
        assert list(columns) == list(SETTINGS) and all(c["episodes"] == 2 for c in columns.values())
        assert "in_view" not in columns["the paper's sensor"] and "in_view" in columns["nominal"]
    assert results["sensing_meta"]["the paper's sensor"]["camera_fov_deg"] is None
    tables = sensing_tables(results)
    assert [t.name for t in tables] == list(SECTIONS) and all(len(t.rows) == 1 for t in tables)
    plots.sensing_curves(results, tmp_path)
    assert (tmp_path / "sensing.png").stat().st_size > 0


def test_the_env_state_keeps_the_fields_saved_runs_hold(key):
    """Every checkpoint holds env states, and orbax restores only into the tree it saved: a state
    field added even as None by default stops every saved run from loading. A change to these
    fields must raise training.settings.RUN_FORMAT (runs of the old format then say so)."""
    from uavland_jax.training.settings import RUN_FORMAT

    sim = UAVLanding().reset(key).pipeline_state
    paths, _ = jax.tree_util.tree_flatten_with_path(sim, is_leaf=lambda x: x is None)
    episode = [f".episode.{f}" for f in ("trajectory", "noise_std", "window_len", "window_start", "task", "wind",
                                         "gust_std", "gust_tau", "vehicle")]
    assert [jax.tree_util.keystr(p) for p, _ in paths] == [
        ".uav_pos", ".uav_vel", ".plat_pos", ".plat_vel", ".traj_aux", *episode, ".seed", ".step", ".queue", ".gust",
        ".tilt", ".commands", ".body"]
    assert RUN_FORMAT == 6


def test_the_main_tables_show_the_in_view_share_where_a_camera_saw():
    """A run flown with a camera has the share of steps the camera saw the platform in its tracking and
    landing tables (Table 4's metric); a run without one has the tables as before."""
    from uavland_jax.evaluation.report import IN_VIEW, landing_table, tracking_table

    ci = lambda name, value: {name: value, f"{name}_ci_low": value, f"{name}_ci_high": value}  # noqa: E731
    track = dict(ci("rmse_x", 0.1), **ci("rmse_y", 0.2), **ci("tsr", 90.0), episodes=4)
    land = dict(success_rate=50.0, ci_low=10.0, ci_high=90.0, crash_rate=0.0, timeout_rate=50.0, episodes=4)
    tables = ((track, lambda section: tracking_table({"s": section}, "s", None, "t", "t")),
              (land, lambda section: landing_table({"s": section}, "s", "t", "t", with_paper=False)))
    for summary, table in tables:
        seen = table({"policy": {"linear": dict(summary, in_view=80.0)}, "pid": {"linear": summary}})
        assert seen.header[-2] == IN_VIEW and [row[-2] for row in seen.rows] == ["80.0", ""]
        plain = table({"pid": {"linear": summary}})
        assert IN_VIEW not in plain.header and len(plain.header) == len(seen.header) - 1
