"""Faults a careful user meets: damaged checkpoints, a folder in use, unwritable places, a full
disk, impossible sizes, changed flags on resume, bad trajectory definitions. Each ends in one
`error:` line (no traceback) with exit status 2 (1 when a run stops), and what was written
before stays intact."""

import dataclasses
import errno
import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import TINY, tiny_args
from scripts import eval_script, train_script
from uavland_jax.control import pid_controller
from uavland_jax.env import register_trajectory, registered_trajectories
from uavland_jax.training import build, checkpoint, fit, load, load_training, resume
from uavland_jax.training.checkpoint import CheckpointError, latest_step, steps, verify
from uavland_jax.training.lock import RunLock
from uavland_jax.training.loop import FINISHED, SAVE_FAILED, run_dir_saver

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts


def error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = [line for line in err.strip().splitlines() if line.startswith("error: ")]
    assert len(lines) == 1, err
    return lines[0]


def exits(code, main, argv):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == code


def newest(run):
    return run / "checkpoints" / str(latest_step(run / "checkpoints"))


def damage(path, how):
    data = path.read_bytes()
    if how == "flip":
        path.write_bytes(data[:len(data) // 2] + bytes([data[len(data) // 2] ^ 0xFF]) + data[len(data) // 2 + 1:])
    elif how == "truncate":
        path.write_bytes(data[:len(data) // 2])
    elif how == "garbage":
        path.write_bytes(b"not a checkpoint" * 4)
    else:
        path.unlink()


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


@pytest.mark.slow
def test_resume_falls_back_to_the_newest_intact_checkpoint_and_keeps_history(tiny_run, tmp_path, capsys):
    """The newest checkpoint damaged: --resume says it skipped it, continues from the one before,
    ends where an uninterrupted run ends, and metrics.jsonl holds each epoch once, its wall time
    growing across the two processes."""
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    damage(next((newest(run) / "state").rglob("manifest.ocdbt")), "flip")
    before = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert train_script.main(["--run-dir", str(run), "--resume"]) == 0
    err = capsys.readouterr().err
    assert "skipped checkpoint" in err and "set aside checkpoint 320" in err and "Traceback" not in err
    assert (run / "checkpoints" / "damaged-320").is_dir()  # kept for inspection, never loaded
    for a, b in zip(jax.tree.leaves(load_training(tiny_run)[1].agent), jax.tree.leaves(load_training(run)[1].agent)):
        np.testing.assert_array_equal(a, b)
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["env_steps"] for r in records] == [r["env_steps"] for r in before] == [80, 160, 240, 320]
    assert records[-1]["wall_s"] > records[-2]["wall_s"] == before[-2]["wall_s"]


def test_no_intact_checkpoint_is_one_line(tiny_run, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    for step in steps(run / "checkpoints"):
        (run / "checkpoints" / str(step) / "digest.json").unlink()
    exits(2, train_script.main, ["--run-dir", str(run), "--resume"])
    assert "verifies" in error_line(capsys)
    exits(2, eval_script.main, ["--checkpoint", str(run), "--episodes", "2"])
    assert "verifies" in error_line(capsys)


def test_resume_refuses_changed_flags(tiny_run, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    exits(2, train_script.main, ["--run-dir", str(run), "--resume", "--num-envs", "16", "--ddpg.gamma", "0.9"])
    line = error_line(capsys)
    assert "--num-envs" in line and "--ddpg.gamma" in line
    assert latest_step(run / "checkpoints") == 320


def test_a_folder_in_use_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    with RunLock(run):  # another process's run, as far as the lock can tell
        exits(2, train_script.main, TINY + ["--run-dir", str(run)])
        assert "in use by pid" in error_line(capsys)
    assert not (run / "metrics.jsonl").exists()
    (run / ".lock").write_text("pid 999999 on elsewhere")  # its holder was killed
    with RunLock(run):
        assert "took over the lock of pid 999999" in capsys.readouterr().err


@pytest.mark.slow
def test_a_full_disk_stops_the_fit_and_resume_finishes_it(tiny_run, tmp_path):
    args = tiny_args(tmp_path / "run")
    trainer, eval_env = build(args)
    saves, real_save = [], run_dir_saver(args, trainer)

    def filling_up(*checkpoint):
        saves.append(1)
        if len(saves) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(*checkpoint)

    result = fit(trainer, eval_env, args, save=filling_up)
    assert result.stopped == SAVE_FAILED and result.env_steps == 240
    assert result.error == "cannot write the checkpoint at 240 env steps (No space left on device)"
    assert steps(args.run_dir / "checkpoints") == [160, 80]
    for step in (80, 160):
        verify(args.run_dir / "checkpoints", step)
    args, trainer, state, record = resume.restore(dataclasses.replace(args, resume=True))
    assert record["env_steps"] == 160
    assert fit(trainer, eval_env, args, state, record, save=run_dir_saver(args, trainer)).stopped == FINISHED
    uninterrupted, resumed = (jax.tree.leaves(load_training(run)[1].agent) for run in (tiny_run, args.run_dir))
    for a, b in zip(uninterrupted, resumed):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("flags, says", [
    (["--buffer-size", "10000000000"], "--buffer-size"),
    (["--total-steps", "3000000000"], "2^31"),
    (["--ddpg.actor-lr", "inf"], "learning rates"),
    (["--ddpg.actor-lr", "1e6", "--ddpg.critic-lr", "1e6"], "learning rates"),
    (["--dqn.lr", "2", "--algo", "dqn-single"], "learning rate"),
    (["--dqn.gamma", "0.5"], "do not apply"),
    (["--checkpoint-every-s", "0"], "--checkpoint-every-s"),
    (["--seed", "99999999999"], "--seed"),
])
def test_impossible_settings_are_one_line_before_anything_is_written(flags, says, tmp_path, capsys):
    exits(2, train_script.main, flags + ["--run-dir", str(tmp_path / "run")])
    assert says in error_line(capsys)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("run_dir", ["", "."])
def test_the_current_folder_is_not_a_run_folder(run_dir, capsys):
    exits(2, train_script.main, ["--run-dir", run_dir])
    assert "--run-dir" in error_line(capsys)


def test_unwritable_places_are_found_before_the_work(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    exits(2, train_script.main, TINY + ["--run-dir", str(blocker / "run")])
    assert "cannot write into" in error_line(capsys)
    exits(2, eval_script.main, ["--controller", "pid", "--episodes", "2", "--out", str(blocker / "out")])
    assert "cannot write into" in error_line(capsys)
    assert blocker.read_text() == "keep me"


@pytest.mark.parametrize("argv, says", [
    (["--episodes", "many"], "many"), (["--no-such-flag"], "no-such-flag"), (["--policy", "worst"], "worst"),
    ([], "--checkpoint"), (["--controller", "pid", "--seed", "-1"], "--seed"),
    (["--controller", "pid", "--episodes", "100000000"], "GB"),
    (["--controller", "pid", "--animate-sigma", "nan"], "--animate-sigma"),
    (["--controller", "pid", "--animate-sigma", "inf"], "--animate-sigma"),
    (["--controller", "pid", "--animate-sigma", "-1"], "--animate-sigma"),
])
def test_eval_argument_errors_are_one_line(argv, says, capsys):
    exits(2, eval_script.main, argv)
    assert says in error_line(capsys)


def test_a_full_disk_is_found_before_evaluating(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(shutil, "disk_usage", lambda path: shutil._ntuple_diskusage(10**9, 10**9, 10**6))
    exits(2, eval_script.main, ["--controller", "pid", "--episodes", "100", "--dump", str(tmp_path / "dump")])
    assert "GB free" in error_line(capsys)
    assert not any((tmp_path / "dump").iterdir())


def still(u, pos, params):
    return pos, jnp.zeros(2), jnp.zeros(8)


def keep(aux, pos, vel, u, params):
    return aux, vel


@pytest.mark.parametrize("name, init, step, says", [
    ("", still, keep, "non-empty string"),
    (123, still, keep, "non-empty string"),
    ("bad", None, keep, "init must be a function"),
    ("bad", still, 3.0, "step must be a function"),
    ("bad", lambda u, pos, params: (pos, pos), keep, "init returned"),
    ("bad", lambda u, pos, params: (pos, jnp.zeros(3), jnp.zeros(8)), keep, "init returned"),
    ("bad", lambda u, pos, params: (pos, pos, jnp.zeros(5)), keep, "init returned"),
    ("bad", still, lambda aux, pos, vel, u, params: (aux, vel[0]), "step returned"),
    ("bad", still, lambda aux, pos, vel, u, params: (aux, jnp.zeros(2, jnp.int32)), "step returned"),
    ("bad", still, lambda aux, pos, vel, u, params: 1 / 0, "step failed when traced"),
])
def test_bad_trajectory_definitions_are_refused_by_name(name, init, step, says):
    known = registered_trajectories()
    with pytest.raises(ValueError, match=says) as error:
        register_trajectory(name, init, step)
    assert repr(name) in str(error.value) or "name" in str(error.value)
    assert registered_trajectories() == known  # nothing half-registered


def test_a_checkpoint_removed_while_it_is_read_gives_way_to_the_newest_intact(tiny_run, tmp_path, capsys,
                                                                                monkeypatch):
    """As when a run training into the folder drops a checkpoint that eval.py had just verified."""
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    newer, older = steps(run / "checkpoints")[:2]
    real, removing = checkpoint.latest_verified_step, {newer}

    def then_removed(directory):
        step = real(directory)
        if step in removing:
            shutil.rmtree(directory / str(step))
        return step

    monkeypatch.setattr(checkpoint, "latest_verified_step", then_removed)
    saved = load.load_policy(run)
    assert saved.meta["env_steps"] == older
    (warning,) = capsys.readouterr().err.strip().splitlines()
    assert warning.startswith("warning: skipped checkpoint") and str(newer) in warning and "removed" in warning
    removing.add(older)  # every one removed as it is read: one error in the end
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load.load_policy(run)


def test_a_checkpoint_without_its_digest_is_unfinished(tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    (newest(run) / "digest.json").unlink()
    with pytest.raises(CheckpointError, match="no digest"):
        verify(run / "checkpoints", 320)


def test_a_non_finite_platform_ends_the_episode_as_a_failure(capsys):
    """A trajectory that passes registration but later returns NaN: its episodes end (not run on
    for ever with a NaN platform), count as platform_invalid, and the evaluation says so."""
    from uavland_jax.env import trajectories
    from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_summary
    from uavland_jax.evaluation.report import landing_table

    def blows_up(aux, pos, vel, u, params):
        return aux + 1.0, jnp.where(aux[0] > 20, jnp.nan, 1.0) * jnp.ones(2)

    register_trajectory("blows_up", still, blows_up)
    try:
        hover = lambda env: pid_controller(env)  # noqa: E731
        evaluator = Evaluator({"pid": hover}, episodes=4, trajectories=("linear", "blows_up"))
        metrics, _ = evaluator.run("pid", Condition("tracking", 0.0))
        cells = evaluator.per_trajectory(metrics)
        assert cells["blows_up"]["platform_invalid"].tolist() == [1, 1, 1, 1]
        assert cells["blows_up"]["steps"].max() <= 22 and cells["linear"]["platform_invalid"].sum() == 0
        summaries = {t: landing_summary(m) for t, m in cells.items()}
        assert summaries["blows_up"]["platform_invalid_rate"] == 100.0
        table = landing_table({"landing": {"pid": summaries}}, "landing", "t", "t", with_paper=False)
        assert table.header[-2] == "invalid platform (%)" and table.rows[1][-2] == "100.0"
        err = capsys.readouterr().err
        assert "'blows_up' gave a non-finite platform state in 4 of 4 episodes" in err
    finally:
        del trajectories._REGISTRY["blows_up"]


def test_motion_the_env_changes_is_reported_once(capsys):
    from uavland_jax.evaluation.protocols import Condition, Evaluator

    evaluator = Evaluator({"pid": pid_controller}, episodes=8, trajectories=("random2",))
    for sigma in (0.0, 1.0):
        metrics, _ = evaluator.run("pid", Condition("tracking", sigma))
        assert metrics["platform_clipped_steps"].sum() > 0
    err = capsys.readouterr().err
    assert err.count("note: trajectory 'random2' asked for motion the env changed") == 1
