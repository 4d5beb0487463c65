"""Faults the library meets: a full disk mid-run, a checkpoint removed while it is read or left
without its digest, bad trajectory definitions, a platform that leaves the numbers. Each is one
clear error, and what was written before stays intact; the command lines' one-line errors and
exit codes for these and the rest (damaged checkpoints, a folder in use, unwritable places,
impossible sizes, changed flags on resume) are in test_cli_*.py."""

import dataclasses
import errno
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import tiny_args
from helpers import newest
from uavland_jax.control import pid_controller
from uavland_jax.env import register_trajectory, registered_trajectories
from uavland_jax.training import build, checkpoint, fit, load, load_training, resume
from uavland_jax.training.checkpoint import CheckpointError, steps, verify
from uavland_jax.training.loop import FINISHED, SAVE_FAILED, run_dir_saver

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts


@pytest.mark.nightly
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


def test_a_policy_name_where_the_agent_goes_is_refused_by_name(tiny_run):
    with pytest.raises(TypeError, match="agent must be an agent's index, got 'last'"):
        load.load_policy(tiny_run, "last")
