"""Brax's own agents run on our env, with per-trajectory landing from Brax's evaluator."""

import jax
import numpy as np
import pytest
from brax.envs.wrappers.training import EpisodeWrapper, EvalWrapper, VmapWrapper

from uavland_jax import UAVLanding
from uavland_jax.agents import brax_peers

TRAJECTORIES = ("linear", "circular", "random1", "random2")


def test_brax_eval_wrapper_scans_over_our_env():
    """Brax's evaluator adds a metric at reset; the env's step must keep it (a scan carry)."""
    env = EvalWrapper(VmapWrapper(EpisodeWrapper(brax_peers.TrajectoryMetrics(UAVLanding(trajectory=TRAJECTORIES)), 600, 1)))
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


def test_brax_sac_trains_on_our_env():
    env = UAVLanding(trajectory=TRAJECTORIES, action_dims=2)
    records = []
    progress = brax_peers.timed_progress(env.trajectory_names, target=1.0, budget_s=1e9, on_eval=records.append)
    result = brax_peers.train("brax-sac", env, num_timesteps=4096, num_evals=3, num_eval_envs=16, num_envs=16,
                              min_replay_size=256, batch_size=32, grad_updates_per_step=1, progress=progress)
    make_policy, params, _ = result
    assert [r["step"] for r in records][0] == 0 and records[-1]["step"] >= 4096
    assert set(records[0]["landing"]) == set(TRAJECTORIES)
    assert all(0.0 <= v <= 1.0 for r in records for v in r["landing"].values())
    action, _ = make_policy(params, deterministic=True)(np.zeros(env.observation_size, np.float32), jax.random.PRNGKey(0))
    assert action.shape == (2,)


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
