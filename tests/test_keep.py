"""Which actor a run keeps (train.py --keep): the robust targets' score, and the targets rule in a run."""

import numpy as np
import pytest

from conftest import tiny_args, train_run
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.evaluation.targets import LANDING_CONDITIONS, TRACKING_CONDITIONS, target_margins, target_score
from uavland_jax.training import build, load_policy
from uavland_jax.training.keep import TargetsRule
from uavland_jax.training.load import load_training

NUM_LANDING, NUM_TRACKING = len(LANDING_CONDITIONS), len(TRACKING_CONDITIONS)


def grid(landing=1.0, tsr=0.9, trajectories=2):
    """A grid of (conditions, trajectories): every landing cell `landing`, every tracking cell `tsr`."""
    return np.concatenate([np.full((NUM_LANDING, trajectories), landing, np.float32),
                           np.full((NUM_TRACKING, trajectories), tsr, np.float32)])


def score(g, pid):
    return float(target_score(target_margins(g, pid)))


def test_a_target_is_judged_by_the_share_of_its_failure_allowance_left():
    pid = grid(tsr=0.5)
    margins = np.asarray(target_margins(grid(), pid))
    assert margins.shape == ((NUM_LANDING + NUM_TRACKING) * 2,)
    np.testing.assert_allclose(margins[:NUM_LANDING * 2], 1.0)  # no failure: the whole allowance left
    np.testing.assert_allclose(margins[NUM_LANDING * 2:], 0.8, rtol=1e-6)  # (0.9 - 0.5) / (1 - 0.5)
    sigma4 = next(c for c, (_, s, w, _) in enumerate(LANDING_CONDITIONS) if s == 4.0 and w == 0)
    missed = grid()
    missed[sigma4, 1] = 0.94  # target 95 %: a fifth of the allowance overspent
    np.testing.assert_allclose(np.asarray(target_margins(missed, pid))[sigma4 * 2 + 1], -0.2, rtol=1e-5)


def test_more_targets_met_beat_a_wider_margin_then_the_wider_margin_wins():
    pid = grid(tsr=0.5)
    every = (NUM_LANDING + NUM_TRACKING) * 2
    assert score(grid(tsr=1.0), pid) == pytest.approx(every + 2 / 2.001)
    assert score(grid(), pid) == pytest.approx(every + 1.8 / 2.001)  # tracking leaves the least: 0.8
    close = grid(landing=0.998)  # every target met, the sigma-0 one with 0.6 of its allowance left
    assert every < score(close, pid) < score(grid(), pid)
    one_missed = grid()
    one_missed[0, 0] = 0.99  # sigma 0 (target 99.5 %) missed on one trajectory
    assert score(one_missed, pid) < every <= score(close, pid)
    worse_tracking = grid(tsr=0.4)  # below the PID on every tracking cell
    assert score(worse_tracking, pid) < score(one_missed, pid)


@pytest.fixture(scope="module")
def two_seeds(tmp_path_factory):
    """A TINY run of two seeds keeping by the targets (through the library and its log)."""
    args = tiny_args(tmp_path_factory.mktemp("keep") / "run", "--keep", "targets", "--num-seeds", "2")
    return args, train_run(args)


@pytest.mark.slow
@pytest.mark.xdist_group("two_seeds")  # one worker trains the fixture's run
def test_a_run_keeping_by_the_targets_scores_every_seed_on_the_same_episodes(two_seeds):
    """Each seed's kept actor is its best-scoring evaluation's, the record has the windowed cells,
    and the grid flies the same episodes at every evaluation."""
    args, result = two_seeds
    for agent, best in enumerate(result.best):
        assert "robust targets met" in best["kept_for"] and best["env_steps"] in (160, 320)
        assert best["score"] == pytest.approx(float(result.state.best.score[agent]))
    assert "eval/landing_window50_linear_sigma4" in result.evaluation and "eval/targets_met" in result.evaluation
    trainer, eval_env = build(args)
    _, state, _, _ = load_training(args.run_dir)
    rule = TargetsRule(trainer, eval_env, args.eval_episodes)
    params = trainer.policy_params(state)
    first, again = rule.evaluate(params, 1), rule.evaluate(params, 2)
    assert first.shape == (2, NUM_LANDING + NUM_TRACKING, 1)
    np.testing.assert_array_equal(first, again)
    # The last evaluation flew the last actor on these very episodes: the kept one scored at least as well.
    assert (rule.score(first) <= np.asarray(state.best.score) + 1e-6).all()


@pytest.mark.slow
@pytest.mark.xdist_group("two_seeds")  # one worker trains the fixture's run
def test_the_agents_of_a_run_share_one_compiled_evaluation_and_fly_as_each_alone(two_seeds):
    args, _ = two_seeds
    agents = [load_policy(args.run_dir, agent=i) for i in range(2)]
    alone = agents[1].controller
    evaluator = Evaluator({"0": agents[0].controller, "1": alone,
                           "1 alone": lambda env: alone.build(alone.params, env)}, 4, trajectories=("linear",))
    condition = Condition("landing", 2.0)
    runs = {name: evaluator.run(name, condition)[0] for name in evaluator.controllers}
    assert len(evaluator._compiled) == 2  # the run's program (both agents), the closure's
    for k in ("landed", "crashed", "steps"):
        np.testing.assert_array_equal(runs["1"][k], runs["1 alone"][k])
    np.testing.assert_allclose(runs["1"]["rmse_x"], runs["1 alone"]["rmse_x"], rtol=1e-4)
    assert not np.array_equal(runs["0"]["rmse_x"], runs["1"]["rmse_x"])  # each agent its own weights
