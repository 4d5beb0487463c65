"""train.py end to end on tiny runs: bad input, checkpoints, resume, non-finite losses; eval.py
on the checkpoint."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import TINY, tiny_args
from scripts import eval_script, export_script, train_script
from uavland_jax.agents.critic_state import critic_input_size
from uavland_jax.training import build, fit, run_dir_saver
from uavland_jax.training.checkpoint import latest_step
from uavland_jax.training.load import load_policy, load_training
from uavland_jax.training.loop import NON_FINITE
from uavland_jax.training.settings import GROUPS, TrainArgs, args_from_meta, run_meta

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts


def one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


@pytest.mark.parametrize("argv", [["--trajectory", "figure8"], ["--num-envs", "0"], ["--num-envs", "many"],
                                  ["--no-such-flag"], ["--noise-std", "-1"], ["--ddpg.guide"],
                                  ["--algo", "ddpg-3d", "--ddpg.reward-scale", "0"]])
def test_bad_flags_give_one_line_and_exit_2(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        train_script.main(argv + ["--run-dir", str(tmp_path / "run")])
    assert exit_.value.code == 2
    one_error_line(capsys)
    assert not (tmp_path / "run").exists()


def test_run_dir_that_is_a_file(tmp_path, capsys):
    path = tmp_path / "file"
    path.write_text("keep me")
    with pytest.raises(SystemExit) as exit_:
        train_script.main(TINY + ["--run-dir", str(path)])
    assert exit_.value.code == 2 and "is a file" in one_error_line(capsys)
    assert path.read_text() == "keep me"


def test_resume_from_an_unreadable_checkpoint(tmp_path, capsys):
    broken = tmp_path / "run" / "checkpoints" / "320"
    broken.mkdir(parents=True)
    (broken / "garbage").write_text("not a checkpoint")
    with pytest.raises(SystemExit) as exit_:
        train_script.main(["--run-dir", str(tmp_path / "run"), "--resume"])
    assert exit_.value.code == 2 and "cannot resume" in one_error_line(capsys)


def final_actor(run_dir):
    trainer, state, _, _ = load_training(run_dir)
    return trainer.policy_params(state)


@pytest.mark.slow
def test_interrupted_and_resumed_run_equals_an_uninterrupted_one(tiny_run, tmp_path, capsys):
    whole, split = tiny_run, tmp_path / "split"  # tiny_run: TINY, uninterrupted
    # A time budget stops the second run after its first epoch; --resume continues it.
    assert train_script.main(TINY + ["--run-dir", str(split), "--time-budget", "1e-9"]) == 0
    assert latest_step(split / "checkpoints") == 80
    assert train_script.main(["--run-dir", str(split), "--resume"]) == 0
    assert "final checkpoint" in capsys.readouterr().out
    assert latest_step(split / "checkpoints") == 320
    for a, b in zip(jax.tree.leaves(final_actor(whole)), jax.tree.leaves(final_actor(split))):
        np.testing.assert_array_equal(a, b)
    lines = (split / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 4  # one record an epoch, across both invocations
    # An existing run is never overwritten.
    with pytest.raises(SystemExit):
        train_script.main(TINY + ["--run-dir", str(whole)])


@pytest.mark.slow
def test_non_finite_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path):
    args = tiny_args(tmp_path / "run")
    trainer, eval_env = build(args)
    good_epoch = trainer.epoch

    def poisoned(ts):  # the third epoch's loss is NaN
        ts, stats = good_epoch(ts)
        return ts, dict(stats, critic_loss=jnp.where(ts.runner.env_steps > 160, jnp.nan, stats["critic_loss"]))

    trainer.epoch = poisoned
    result = fit(trainer, eval_env, args, save=run_dir_saver(args, trainer))
    assert result.stopped == NON_FINITE and result.error == "non-finite loss at 240 env steps"
    assert latest_step(tmp_path / "run" / "checkpoints") == 160
    load_training(tmp_path / "run")  # still readable


@pytest.mark.slow
def test_algo_and_num_seeds_reach_the_checkpoint_and_eval_reads_it(tmp_path, capsys):
    run = tmp_path / "run"
    assert train_script.main(TINY + ["--run-dir", str(run), "--num-seeds", "2", "--algo", "td3"]) == 0
    out = capsys.readouterr().out
    assert "± " in out  # the spread over seeds
    kernel = final_actor(run)["params"]["fc1"]["kernel"]
    assert kernel.shape[0] == 2 and not np.allclose(kernel[0], kernel[1])
    saved = load_policy(run, agent=1)
    assert saved.algo == "td3" and saved.settings["twin_critics"] and saved.settings["policy_delay"] == 2
    argv = ["--checkpoint", str(run), "--agent", "1", "--episodes", "4", "--trajectories", "linear", "--sigmas", "0"]
    assert eval_script.main(argv) == 0
    assert "| linear |" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        eval_script.main(["--checkpoint", str(tmp_path / "nowhere"), "--episodes", "4"])
    assert exit_.value.code == 2
    one_error_line(capsys)


@pytest.mark.parametrize("algo", ["ddpg-3d", "dqn-multi"])
def test_saved_settings_rebuild_the_same_args(algo):
    """A checkpoint's settings (JSON: tuples come back as lists) rebuild the TrainArgs that wrote
    them, for every family's config (a list would otherwise differ from the tuple default), and
    another version's defaults of the family the run did not use do not stop it loading."""
    args = TrainArgs.defaults(algo)
    meta = json.loads(json.dumps(run_meta(args, args.env.params())))
    assert args_from_meta(meta) == args
    # The other family's saved settings never shaped the run: other defaults then still load.
    other = "dqn" if args.family == "ddpg" else "ddpg"
    meta["args"][other]["gamma"] = 0.5
    assert args_from_meta(meta) == args


def test_a_run_saved_with_the_faithful_flag_loads_as_ddpg_faithful():
    args = TrainArgs.defaults("ddpg-faithful")
    meta = json.loads(json.dumps(run_meta(args, args.env.params())))
    meta["args"].update(algo="ddpg", faithful=True)  # as the version with --faithful wrote it
    assert args_from_meta(meta) == args


def test_settings_saved_before_they_were_grouped_still_load():
    """A checkpoint of the version whose env, filter and process settings were TrainArgs' own fields."""
    args = TrainArgs.defaults("ddpg")
    args = dataclasses.replace(args, env=dataclasses.replace(args.env, noise_std=(1.0,), trajectory="linear"))
    meta = json.loads(json.dumps(run_meta(args, args.env.params())))
    for group in GROUPS:
        meta["args"].update(meta["args"].pop(group))
    assert args_from_meta(meta) == args


@pytest.mark.slow
def test_windy_run_on_the_attitude_plant_trains_and_evaluates_under_disturbances(tmp_path, capsys):
    """The wind and vehicle flags reach the run; its critic sees the air's velocity, its filter
    estimates the push; the disturbance tables and figure come out whole; export.py refuses it."""
    from uavland_jax.evaluation import plots
    from uavland_jax.evaluation.disturbances import PLANTS, WIND_SPEEDS, disturbance_tables, evaluate_disturbances

    run = tmp_path / "run"
    flags = ["--wind-speed", "0", "4", "--plant", "attitude", "--command-delay", "1", "--disturbance-std", "0.3"]
    assert train_script.main(TINY + flags + ["--run-dir", str(run)]) == 0
    saved = load_policy(run)
    p = saved.env_params
    assert (p.wind_speed, p.plant, p.command_delay) == ((0.0, 4.0), "attitude", 1)
    assert saved.hybrid.kalman.disturbance_std == 0.3 and critic_input_size(saved.hybrid, True) == 8 + 8 + 2 + 2
    results = evaluate_disturbances({"policy": saved.controller}, p, 2, 0, ("linear",), 50)
    cells = results["landing_wind"]["policy"]["linear"]["2.0"]
    assert list(cells) == [str(w) for w in WIND_SPEEDS] and all(c["episodes"] == 2 for c in cells.values())
    assert list(results["landing_plant"]["policy"]["linear"]["0.0"]) == list(PLANTS)
    wind_table, plant_table = disturbance_tables(results)
    assert len(wind_table.rows) == 2 and len(wind_table.header) == 3 + len(WIND_SPEEDS) + 1
    plots.disturbance_curves(results, tmp_path)
    assert (tmp_path / "disturbances.png").stat().st_size > 0
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        export_script.main(["--checkpoint", str(run), "--out", str(tmp_path / "export")])
    assert exit_.value.code == 2 and "wind" in one_error_line(capsys)
    assert not (tmp_path / "export").exists()
