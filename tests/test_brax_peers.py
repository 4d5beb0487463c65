"""Brax's own agents run on our env, with per-trajectory landing from Brax's evaluator."""

import json

import jax
import numpy as np
import pytest
from brax.envs.wrappers.training import EpisodeWrapper, EvalWrapper, VmapWrapper

import eval as eval_script
import train as train_script
from uavland_jax import EnvParams, UAVLanding
from uavland_jax.agents import brax_peers
from uavland_jax.env import PAPER_TRAJECTORIES

TRAJECTORIES = PAPER_TRAJECTORIES


def test_brax_eval_wrapper_scans_over_our_env():
    """Brax's evaluator adds a metric at reset; the env's step must keep it (a scan carry)."""
    metrics = brax_peers.TrajectoryMetrics(UAVLanding(trajectory=TRAJECTORIES))
    env = EvalWrapper(VmapWrapper(EpisodeWrapper(metrics, 600, 1)))
    state = env.reset(jax.random.split(jax.random.PRNGKey(0), 64))
    action = np.zeros((64, 2), np.float32)
    final = jax.jit(lambda s: jax.lax.scan(lambda s, _: (env.step(s, action), None), s, None, length=600)[0])(state)
    m = final.info["eval_metrics"].episode_metrics
    ended = sum(np.asarray(m[f"ended_{t}"]) for t in TRAJECTORIES)
    np.testing.assert_array_equal(ended, 1.0)  # every episode ends once (landing, crash or time limit)
    landed = sum(np.asarray(m[f"landed_{t}"]) for t in TRAJECTORIES)
    np.testing.assert_array_equal(landed, np.asarray(m["success"]))
    trajectory = np.asarray(state.pipeline_state.episode.trajectory)
    for i, t in enumerate(TRAJECTORIES):
        np.testing.assert_array_equal(np.asarray(m[f"ended_{t}"]), trajectory == i)


def test_landing_by_trajectory():
    metrics = {"eval/episode_landed_a": 0.25, "eval/episode_ended_a": 0.5,
               "eval/episode_landed_b": 0.0, "eval/episode_ended_b": 0.5}
    assert brax_peers.landing_by_trajectory(metrics, ("a", "b")) == {"a": 0.5, "b": 0.0}


def test_train_py_runs_brax_sac_and_eval_py_reads_its_policy(tmp_path, capsys):
    """train.py --algo brax-sac runs Brax's SAC on our env, logs per-trajectory landing and
    saves a policy that eval.py loads like any run and evaluates beside the PID."""
    run = tmp_path / "sac"
    argv = ["--algo", "brax-sac", "--total-steps", "4096", "--num-envs", "16", "--noise-std", "0", "--window-len", "0",
            "--run-dir", str(run)]
    with pytest.MonkeyPatch.context() as patch:  # a small replay for a short test run
        patch.setitem(brax_peers.SAC_SETTINGS, "min_replay_size", 256)
        assert train_script.main(argv) == 0
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert records[0]["env_steps"] == 0 and records[-1]["env_steps"] >= 4096
    assert all(0.0 <= r[f"eval/landing_{t}"] <= 100.0 for r in records for t in TRAJECTORIES)
    argv = ["--checkpoint", str(run), "--episodes", "2", "--trajectories", "linear", "--sigmas", "0"]
    assert eval_script.main(argv) == 0
    assert "| linear | policy |" in capsys.readouterr().out


def test_progress_stops_at_the_target_or_the_budget():
    metrics = lambda x: {"eval/episode_landed_a": x, "eval/episode_ended_a": 1.0, "eval/walltime": 0.0}  # noqa: E731
    seen = []
    progress = brax_peers.timed_progress(("a",), target=0.9, budget_s=1e9, on_eval=seen.append)
    progress(0, metrics(0.5))  # below the target: goes on
    with pytest.raises(brax_peers.Stop):
        progress(100, metrics(0.95))
    assert [r["landing"]["a"] for r in seen] == [0.5, 0.95]
    with pytest.raises(brax_peers.Stop):
        brax_peers.timed_progress(("a",), target=0.9, budget_s=0.0, on_eval=seen.append)(0, metrics(0.0))


def test_brax_sac_learns_an_easy_setting():
    """Brax's SAC with our settings, 200 000 env steps on the UAV starting within 1 m of a slow
    linear or circular platform: greedy landing rises from 0. (Brax's PPO learns the full task in
    the benchmarks, after about 20 M env steps: too slow for a unit test.)"""
    env = UAVLanding(EnvParams(action_dims=2, trajectory=("linear", "circular"), init_offset_max=1.0,
                               linear_speed=(1.0, 2.0), circle_speed=(1.0, 2.0)))
    records = []
    progress = brax_peers.timed_progress(env.trajectory_names, target=1.0, budget_s=1e9, on_eval=records.append)
    brax_peers.train("brax-sac", env, num_timesteps=200_000, num_evals=5, num_eval_envs=128, min_replay_size=2048,
                     progress=progress)
    landing = [np.mean(list(r["landing"].values())) for r in records]
    assert max(landing) > landing[0] + 0.4, landing
