"""eval.py's command line: the comparison and the animation flags, the results written against a
recomputation from the dump, Table A5, and every bad checkpoint or argument in one line."""

import json
import shutil

import numpy as np
import pytest

from conftest import tiny_args, train_run
from helpers import damage, newest
from scripts import error_line, eval_script, exits, run
from uavland_jax.training.checkpoint import seal, verify

pytestmark = pytest.mark.integration  # whole runs through the scripts


def test_eval_py_as_a_user_runs_it_prints_the_tables():
    done = run("eval.py", "--controller", "pid", "--episodes", "2", "--trajectories", "linear", "--sigmas", "0")
    assert done.returncode == 0 and done.stderr.count("error:") == 0, done.stderr[-2000:]
    assert "Table 3" in done.stdout and "| linear | pid |" in done.stdout


@pytest.mark.nightly
def test_compare_table_and_files(tiny_run, tmp_path, capsys):
    """Two runs that differ only in their seed are one row over two seeds."""
    other = tmp_path / "seed1"
    train_run(tiny_args(other, "--seed", "1"))
    argv = ["--compare", str(tiny_run), str(other), "--episodes", "4", "--out", str(tmp_path / "out")]
    assert eval_script.main(argv) == 0
    out = capsys.readouterr().out
    assert "Fig. 10" in out and "| pid-kf | ours | 1 |" in out and "| DQN-single | paper (MORSE) |  | 85 |" in out
    (row,) = [line for line in out.splitlines() if line.startswith("| ddpg |")]
    assert row.startswith("| ddpg | ours | 2 |") and row.count("[") == 9  # the worst seed of every cell
    results = json.loads((tmp_path / "out" / "comparison.json").read_text())
    assert results["rows"]["ddpg"] == ["ddpg seed 0", "ddpg seed 1"] and set(results["fig10"]) == {
        "ddpg seed 0", "ddpg seed 1", "pid", "pid-kf"}
    assert results["runs"]["ddpg"] == [str(tiny_run), str(other)]
    assert results["landing"]["ddpg seed 1"]["random2"]["2.0"]["episodes"] == 4
    assert results["training_seconds"]["ddpg"] > 0
    assert (tmp_path / "out" / "comparison.png").stat().st_size > 0


def test_compare_refuses_one_run_twice(tiny_run, tmp_path, capsys):
    shutil.copytree(tiny_run, tmp_path / "copy")
    with pytest.raises(SystemExit) as exit_:
        eval_script.main(["--compare", str(tiny_run), str(tmp_path / "copy"), "--episodes", "4"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "one seed of one experiment twice" in err, err


def test_compare_refuses_mixed_flags(tiny_run, capsys):
    with pytest.raises(SystemExit) as exit_:
        eval_script.main(["--compare", str(tiny_run), "--controller", "pid"])
    assert exit_.value.code == 2 and capsys.readouterr().err.count("\n") == 1


def test_eval_writes_over_earlier_results_only_when_told(tmp_path, capsys):
    """An --out that holds results.json, or a --dump that holds episodes, is refused in one line before anything is
    evaluated or written; --replace writes over them."""
    out, dump = tmp_path / "out", tmp_path / "dump"
    out.mkdir(), dump.mkdir()
    (out / "results.json").write_text("{}")
    argv = ["--controller", "pid", "--episodes", "1", "--trajectories", "linear", "--sigmas", "0", "--out", str(out)]
    exits(2, eval_script.main, argv)
    line = error_line(capsys)
    assert f"--out {out} already holds an evaluation's results" in line and "--replace" in line
    (out / "results.json").unlink()
    (dump / "pid_landing_sigma0_L0.npz").write_bytes(b"earlier")
    exits(2, eval_script.main, argv + ["--dump", str(dump)])
    assert f"--dump {dump} already holds" in error_line(capsys)
    assert not any(out.iterdir()) and (dump / "pid_landing_sigma0_L0.npz").read_bytes() == b"earlier"
    (out / "results.json").write_text("{}")
    assert eval_script.main(argv + ["--replace"]) == 0
    assert "landing" in json.loads((out / "results.json").read_text())


def test_animate_needs_an_out_folder_and_at_most_the_episodes(capsys):
    for argv in (["--controller", "pid", "--animate", "1"],
                 ["--controller", "pid", "--animate", "5", "--episodes", "2", "--out", "x"]):
        with pytest.raises(SystemExit) as exit_:
            eval_script.main(argv)
        assert exit_.value.code == 2 and capsys.readouterr().err.startswith("error: --animate")


def recompute(records, task):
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


@pytest.mark.nightly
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


@pytest.mark.nightly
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


def test_every_file_of_a_checkpoint_is_verified(tiny_run, tmp_path, capsys):
    """A flipped byte in any file of the checkpoint (and a truncated, garbage or missing one):
    eval.py on that checkpoint says which, in one line, and evaluates nothing."""
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    checkpoint = newest(run)
    files = sorted(p for p in checkpoint.rglob("*") if p.is_file() and p.name != "digest.json")
    kinds = {p.relative_to(checkpoint).parts[0] for p in files}
    assert {"state", "meta"} <= kinds and len(files) >= 8
    cases = [(p, "flip") for p in files if p.stat().st_size > 0]
    cases += [(files[-1], how) for how in ("truncate", "garbage", "missing")]
    for path, how in cases:
        original = path.read_bytes()
        damage(path, how)
        exits(2, eval_script.main, ["--checkpoint", str(checkpoint), "--episodes", "2"])
        assert "damaged" in error_line(capsys), (path, how)
        path.write_bytes(original)
    verify(checkpoint.parent, int(checkpoint.name))  # restored: verifies again


@pytest.mark.parametrize("argv, says", [
    (["--episodes", "many"], "many"), (["--no-such-flag"], "no-such-flag"), (["--policy", "worst"], "worst"),
    ([], "--checkpoint"), (["--controller", "pid", "--seed", "-1"], "--seed"),
    (["--controller", "pid", "--episodes", "100000000"], "GB"),
    (["--controller", "pid", "--animate-sigma", "nan"], "--animate-sigma"),
    (["--controller", "pid", "--animate-sigma", "inf"], "--animate-sigma"),
    (["--controller", "pid", "--animate-sigma", "-1"], "--animate-sigma"),
    (["--controller", "pid", "--ground-effect"], "give --vehicles too"),
    (["--controller", "pid", "--episodes", "-3"], "--episodes must be positive"),  # not read as --animate's bound
])
def test_eval_argument_errors_are_one_line(argv, says, capsys):
    exits(2, eval_script.main, argv)
    assert says in error_line(capsys)


def test_a_full_disk_is_found_before_evaluating(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(shutil, "disk_usage", lambda path: shutil._ntuple_diskusage(10**9, 10**9, 10**6))
    exits(2, eval_script.main, ["--controller", "pid", "--episodes", "100", "--dump", str(tmp_path / "dump")])
    assert "GB free" in error_line(capsys)
    assert not any((tmp_path / "dump").iterdir())
