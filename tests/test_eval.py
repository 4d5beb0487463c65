"""eval.py and the evaluation protocols: intervals, shared episodes, the --dump files, bad
checkpoints and atomic results."""

import json
import shutil

import jax
import numpy as np
import pytest

from scripts import eval_script
from uavland_jax.control import pid_controller
from uavland_jax.control.base import Controller
from uavland_jax.evaluation.intervals import mean_interval, wilson_interval
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.files import write_atomically
from uavland_jax.training.checkpoint import seal

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts


def test_wilson_interval_against_hand_values():
    low, high = wilson_interval(50, 100)  # z = 3: centre 0.5, half 3 * sqrt(0.0025 + 0.000225) / 1.09
    np.testing.assert_allclose([low, high], [0.5 - 0.143674, 0.5 + 0.143674], atol=1e-5)
    low, high = wilson_interval(0, 100)
    assert low == 0.0
    np.testing.assert_allclose(high, 9 / 109, rtol=1e-6)  # z^2 / (n + z^2) at p = 0
    np.testing.assert_allclose(wilson_interval(100, 100), [100 / 109, 1.0])  # mirror image


def test_mean_interval_is_three_standard_errors():
    mean, low, high = mean_interval([1.0, 2.0, 3.0, 4.0])
    se = np.std([1, 2, 3, 4], ddof=1) / 2
    np.testing.assert_allclose([mean, low, high], [2.5, 2.5 - 3 * se, 2.5 + 3 * se])


def hover(env):
    """A controller that always commands zero velocity (a second, different controller)."""
    zero = env.velocity_to_action(jax.numpy.zeros(3))
    return Controller(lambda obs, episode: (), lambda carry, obs: (carry, zero))


def test_every_controller_sees_the_same_episodes():
    evaluator = Evaluator({"pid": pid_controller, "hover": hover}, episodes=3, trajectories=("linear", "random2"))
    condition = Condition("tracking", 2.0, 50)
    _, pid = evaluator.run("pid", condition, dump=True)
    _, still = evaluator.run("hover", condition, dump=True)
    np.testing.assert_array_equal(pid["plat_pos"], still["plat_pos"])  # the platform ignores the UAV
    np.testing.assert_array_equal(pid["window_start"], still["window_start"])
    np.testing.assert_array_equal(pid["uav_pos"][0], still["uav_pos"][0])  # the same starts
    assert not np.allclose(pid["uav_pos"][-1], still["uav_pos"][-1])  # but different flights


def recompute(records, mode):
    """Per-episode RMSE x/y, TSR and landing from the raw per-step records, written anew here."""
    done = records["done"][1:]
    alive = np.cumsum(done, axis=0) - done == 0  # up to and including the first done
    err = records["uav_pos"][1:, :, :2] - records["plat_pos"][1:, :, :2]
    dist = np.sqrt((err**2).sum(-1))
    n = alive.sum(0)
    rmse = np.sqrt((err**2 * alive[..., None]).sum(0) / n[:, None])
    tsr = 100 * ((dist < 3.0) * alive).sum(0) / n
    height = records["uav_pos"][1:, :, 2] - records["plat_pos"][1:, :, 2]
    touched = (height < 0.1) & (dist < 0.8)
    landed = (touched * alive).max(0)
    crashed = (((height <= 0) & ~touched) * alive).max(0)
    return rmse[:, 0], rmse[:, 1], tsr, landed, crashed, n


@pytest.mark.slow
def test_results_match_a_recomputation_from_the_dump(tiny_run, tmp_path, capsys):
    out, dump = tmp_path / "out", tmp_path / "dump"
    argv = ["--checkpoint", str(tiny_run), "--episodes", "3", "--trajectories", "linear", "random2",
            "--sigmas", "0", "2", "--out", str(out), "--dump", str(dump)]
    assert eval_script.main(argv) == 0
    assert "paper (MORSE)" in capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    assert set(results) >= {"meta", "tracking", "intermittent", "landing", "noise", "landing_noise"}
    for name in ("table3_tracking.csv", "tableA4_tsr.csv", "fig7_tracking_paths.png", "fig8_noise_curves.png",
                 "fig9_landing_paths.png", "learning_curve.png"):
        assert (out / name).is_file(), name
    for controller in ("policy", "pid"):
        tracking = np.load(dump / f"{controller}_tracking_sigma2_L0.npz")
        landing = np.load(dump / f"{controller}_landing_sigma2_L0.npz")
        windowed = np.load(dump / f"{controller}_landing_sigma2_L50.npz")
        rmse_x, rmse_y, tsr, *_ = recompute(tracking, "tracking")
        _, _, _, landed, crashed, _ = recompute(landing, "landing")
        _, _, _, _, _, steps = recompute(windowed, "landing")
        assert windowed["window_start"].max() <= 100  # landing windows start while the UAV flies
        for i, trajectory in enumerate(("linear", "random2")):
            cell = results["noise"][controller][trajectory]["2.0"]
            episodes = slice(3 * i, 3 * i + 3)
            np.testing.assert_allclose(cell["rmse_x"], rmse_x[episodes].mean(), rtol=1e-4)
            np.testing.assert_allclose(cell["rmse_y"], rmse_y[episodes].mean(), rtol=1e-4)
            np.testing.assert_allclose(cell["tsr"], tsr[episodes].mean(), rtol=1e-4)
            landing_cell = results["landing_noise"][controller][trajectory]["2.0"]
            np.testing.assert_allclose(landing_cell["success_rate"], 100 * landed[episodes].mean())
            np.testing.assert_allclose(landing_cell["crash_rate"], 100 * crashed[episodes].mean())
            timeouts = 100 * (1 - np.maximum(landed, crashed)[episodes]).mean()
            np.testing.assert_allclose(landing_cell["timeout_rate"], timeouts, atol=1e-9)
            seen = 100 * (windowed["window_start"] <= steps)[episodes].mean()
            windowed_cell = results["landing_intermittent"][controller][trajectory]["2.0"]
            np.testing.assert_allclose(windowed_cell["window_seen_rate"], seen)


@pytest.mark.slow
def test_several_checkpoints_add_table_a5(tiny_run, tmp_path, capsys):
    other = tmp_path / "other"
    shutil.copytree(tiny_run, other)
    argv = ["--checkpoint", str(tiny_run), str(other), "--episodes", "2", "--trajectories", "random2",
            "--sigmas", "0", "--out", str(tmp_path / "out")]
    assert eval_script.main(argv) == 0
    assert "Table A5" in capsys.readouterr().out
    width = json.loads((tmp_path / "out" / "results.json").read_text())["width"]
    assert len(width) == 2 and all("random2" in cells for cells in width.values())


def test_bad_checkpoints_give_one_line(tiny_run, tmp_path, capsys):
    corrupt = tmp_path / "corrupt" / "checkpoints" / "80"
    corrupt.mkdir(parents=True)
    (corrupt / "garbage").write_text("x")
    incompatible = tmp_path / "incompatible"
    shutil.copytree(tiny_run, incompatible)
    step = max((incompatible / "checkpoints").iterdir(), key=lambda p: int(p.name))
    meta_file = step / "meta" / "metadata"
    meta = json.loads(meta_file.read_text())
    meta["args"]["ddpg"]["hidden"] = 24  # the saved networks are 30 wide
    meta_file.write_text(json.dumps(meta))
    seal(step)  # an intact checkpoint, of settings that do not fit its state
    old = tmp_path / "old"
    shutil.copytree(tiny_run, old)
    step = max((old / "checkpoints").iterdir(), key=lambda p: int(p.name))
    meta_file = step / "meta" / "metadata"
    meta_file.write_text(json.dumps(dict(json.loads(meta_file.read_text()), format=1)))
    seal(step)  # an intact checkpoint of an older run format
    for path in (tmp_path / "missing", tmp_path / "corrupt", incompatible, old):
        with pytest.raises(SystemExit) as exit_:
            eval_script.main(["--checkpoint", str(path), "--episodes", "2"])
        assert exit_.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: "), err


def test_results_are_written_whole_or_not_at_all(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("old")
    with pytest.raises(TypeError):
        write_atomically(path, 12345)  # fails while writing
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]
    write_atomically(path, "new")
    assert path.read_text() == "new"
