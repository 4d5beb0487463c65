"""Brax's own agents run on our env, with per-trajectory landing from Brax's evaluator."""


import jax
import numpy as np
import pytest
from brax.envs.wrappers.training import EpisodeWrapper, EvalWrapper, VmapWrapper, wrap

from uavland_jax import EnvParams, UAVLanding
from uavland_jax.agents import brax_peers
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.env import PAPER_TRAJECTORIES
from uavland_jax.rollout import rollout

TRAJECTORIES = PAPER_TRAJECTORIES


@pytest.mark.slow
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


def fixed_actor(x):
    """A deterministic stand-in for a trained actor: a fixed map of the 8 filtered inputs to (vx, vy)."""
    weights = jax.random.normal(jax.random.PRNGKey(3), (x.shape[-1], 2))
    return jax.numpy.tanh(x @ weights)


@pytest.mark.nightly
def test_filtered_perception_is_the_hybrid_controller():
    """Brax's agents on our perception (the -kf rows) fly exactly what our hybrid controller flies
    with the same actor: same estimate as input, Table 2 on it, vertical priority; the filter's
    belief lives in the pipeline state, so Brax's auto-reset restarts it with each episode."""
    params = EnvParams(action_dims=3, trajectory=TRAJECTORIES, noise_std=(2.0,), window_len=(30,), max_steps=150)
    env = UAVLanding(params)
    steps, n = 200, 16  # past the time limit: every episode ends
    records = rollout(env, hybrid_controller(env, HybridStrategy(params), fixed_actor), jax.random.PRNGKey(5), n, steps,
                      record=lambda s, a: dict(pos=s.pipeline_state.uav_pos, done=s.done))
    wrapped = brax_peers.FilteredPerception(env)
    assert (wrapped.observation_size, wrapped.action_size) == (8, 2)
    state = jax.vmap(wrapped.reset)(jax.random.split(jax.random.PRNGKey(5), n))

    def body(state, _):
        state = jax.vmap(wrapped.step)(state, jax.vmap(fixed_actor)(state.obs))
        return state, dict(pos=state.pipeline_state.sim.uav_pos, done=state.done)

    _, ours = jax.lax.scan(body, state, None, length=steps)
    alive = np.cumsum(np.asarray(records["done"][:-1]), axis=0) == 0  # steps before each episode's end
    np.testing.assert_allclose(np.asarray(ours["pos"])[alive], np.asarray(records["pos"][1:])[alive], atol=1e-4)
    assert np.asarray(records["done"]).any()  # some episodes ended: the comparison covered whole episodes

    # Under Brax's training wrappers an ended episode restarts with its first belief.
    trained = wrap(wrapped, episode_length=params.max_steps)
    state = trained.reset(jax.random.split(jax.random.PRNGKey(6), n))
    first = state.pipeline_state.belief.mean

    def trained_body(state, _):
        state = trained.step(state, jax.vmap(fixed_actor)(state.obs))
        return state, (state.done, (state.pipeline_state.belief.mean == first).all(-1))

    _, (done, restarted) = jax.jit(lambda s: jax.lax.scan(trained_body, s, None, length=steps))(state)
    done = np.asarray(done) > 0
    assert done.any() and np.asarray(restarted)[done].all()


def test_landing_by_trajectory():
    metrics = {"eval/episode_landed_a": 0.25, "eval/episode_ended_a": 0.5,
               "eval/episode_landed_b": 0.0, "eval/episode_ended_b": 0.5}
    assert brax_peers.landing_by_trajectory(metrics, ("a", "b")) == {"a": 0.5, "b": 0.0}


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


@pytest.mark.nightly
@pytest.mark.parametrize("algo", ["brax-sac", "brax-sac-kf"])
def test_brax_sac_learns_an_easy_setting(algo):
    """Brax's SAC with our settings, on raw readings or on the filter's estimate, 200 000 env steps
    on the UAV starting within 1 m of a slow linear or circular platform: greedy landing rises from
    0. (Brax's PPO learns the full task in the benchmarks, after about 20 M env steps: too slow for
    a unit test.)"""
    env = UAVLanding(brax_peers.env_params(algo, EnvParams(trajectory=("linear", "circular"), init_offset_max=1.0,
                                                           linear_speed=(1.0, 2.0), circle_speed=(1.0, 2.0))))
    records = []
    progress = brax_peers.timed_progress(env.trajectory_names, target=1.0, budget_s=1e9, on_eval=records.append)
    brax_peers.train(algo, env, num_timesteps=200_000, num_evals=5, num_eval_envs=128, min_replay_size=2048,
                     progress=progress)
    landing = [np.mean(list(r["landing"].values())) for r in records]
    assert max(landing) > landing[0] + 0.4, landing
