"""The comparison family: ddpg-2d's fixed descent, ddpg-3d's vertical action, TD3's losses and
delay, the filtered PID, and eval.py --compare. Each learner is also trained briefly."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax import EnvParams, UAVLanding
from uavland_jax.agents import registry
from uavland_jax.agents.critic_state import critic_input_size
from uavland_jax.agents.ddpg.losses import td3_critic_loss
from uavland_jax.agents.dqn import ActionSet, DQNConfig
from uavland_jax.agents.off_policy import OffPolicyTrainer, Transition
from uavland_jax.agents.rewards import RewardSettings
from uavland_jax.control import HybridStrategy, KalmanConfig, pid_controller, pid_kf_controller
from uavland_jax.control.hybrid import vz_to_actor
from uavland_jax.control.kalman import kalman_init
from uavland_jax.env.landing_rules import landing_vz
from uavland_jax.env.params import LANDING
from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_grid
from uavland_jax.training import TrainArgs, build, fit, loop


def belief_at(height, dist):
    """A Kalman belief with the UAV `height` m above the platform and `dist` m away, at rest."""
    obs = jnp.array([dist, 0.0, height, 0, 0, 0, 0, 0, 0, 0, 0, 0], jnp.float32)
    return kalman_init(obs, EnvParams(), KalmanConfig(known_start=False))


def test_actor_vertical_maps_both_ways_and_zero_hovers():
    policy = HybridStrategy(EnvParams(), vertical="actor", vertical_priority=False)
    belief = belief_at(3.0, 2.0)
    assert policy.action_size == 3
    assert float(policy.command(jnp.zeros(3), belief, LANDING)[2]) == 0.0
    low, high = EnvParams().vz_up_limits
    assert float(policy.command(jnp.array([0.0, 0.0, -1.0]), belief, LANDING)[2]) == pytest.approx(low)
    assert float(policy.command(jnp.array([0.0, 0.0, 1.0]), belief, LANDING)[2]) == pytest.approx(high)
    for a in ([0.2, -0.4, -0.7], [0.0, 0.5, 0.3]):
        command = policy.command(jnp.array(a), belief, LANDING)
        np.testing.assert_allclose(policy.executed_action(command, belief, LANDING), a, atol=1e-6)


def test_fixed_vertical_descends_only_when_aligned():
    policy = HybridStrategy(EnvParams(), vertical="fixed", vertical_priority=False)
    assert float(policy.command(jnp.zeros(2), belief_at(3.0, 0.3), LANDING)[2]) == pytest.approx(-1.0)
    assert float(policy.command(jnp.zeros(2), belief_at(3.0, 2.0), LANDING)[2]) == 0.0
    assert float(policy.command(jnp.zeros(2), belief_at(3.0, 8.0), LANDING)[2]) > 0  # lost: climbs back as Table 2 does


def test_guide_flies_table2_vz_in_a_share_of_the_envs_falling_to_none():
    """ddpg-3d's curriculum: a share of the envs fly Table 2's vz (all at the start, about half
    halfway through the exploration's decay, in each half of the batch, none at its end) and the
    buffer keeps that vz; the others fly the actor's."""
    config = dataclasses.replace(registry.default_config("ddpg-3d"), guide=True, explore_decay_steps=1000,
                                 explore_std_start=0.0, explore_std_end=0.0)
    params = EnvParams(action_dims=3)
    agent = registry.make_agent("ddpg-3d", params, config)
    state = agent.init(jax.random.split(jax.random.key(0)))
    n = 64
    belief = jax.tree.map(lambda x: jnp.stack([x] * n), belief_at(3.0, 0.3))  # aligned, 3 m up
    actor_in = jax.vmap(agent.policy.actor_input)(belief)
    table2_vz = float(landing_vz(jnp.float32(3.0), jnp.float32(0.3), params))
    actor_vz = float(agent.policy.command(agent.greedy(state.actor_params, actor_in[0]), belief_at(3.0, 0.3),
                                          LANDING)[2])
    assert table2_vz < -1.0 and abs(actor_vz - table2_vz) > 0.1
    for env_steps, low, high in ((0, 32, 32), (500, 14, 18), (1000, 0, 0)):  # guided envs in each half
        command, stored = agent.explore(state, actor_in, belief, jnp.full(n, LANDING), jnp.int32(env_steps),
                                        jax.random.key(1))
        guided = np.isclose(command[:, 2], table2_vz, atol=1e-5)
        assert np.all(guided | np.isclose(command[:, 2], actor_vz, atol=1e-5))
        assert all(low <= half.sum() <= high for half in (guided[:n // 2], guided[n // 2:])), (env_steps, guided)
        np.testing.assert_allclose(stored[:, 2], vz_to_actor(command[:, 2], params), atol=1e-5)


def test_reward_scale_multiplies_what_both_families_learn_from():
    params = EnvParams(action_dims=3)
    env = UAVLanding(params)
    stepped = env.step(env.reset(jax.random.key(0)), jnp.zeros(3))
    for algo in ("ddpg-3d", "dqn-multi"):
        unscaled = dataclasses.replace(registry.default_config(algo), reward_scale=1.0)
        scaled = dataclasses.replace(unscaled, reward_scale=0.01)
        (r1, d1), (r2, d2) = (registry.make_agent(algo, params, c, total_steps=1000).reward(stepped, None, None)
                              for c in (unscaled, scaled))
        assert np.all(np.asarray(r1) != 0), algo
        np.testing.assert_allclose(r2, 0.01 * np.asarray(r1), rtol=1e-6)
        np.testing.assert_array_equal(d1, d2)


def test_the_smoothness_term_charges_the_step_of_the_horizontal_command():
    params = EnvParams(action_dims=3)
    env = UAVLanding(params)
    keys = jax.random.split(jax.random.key(0), 2)
    stepped = jax.jit(jax.vmap(lambda k: env.step(env.reset(k), jnp.zeros(3))))(keys)
    config = dataclasses.replace(registry.default_config("ddpg"), command_history=1, command_smoothing=0.1)
    plain, smooth = (registry.make_agent("ddpg", params, dataclasses.replace(config, smoothness=s), total_steps=1000)
                     for s in (0.0, 0.5))
    belief = jax.vmap(smooth.policy.perceive_first)(stepped.obs)
    belief = belief.replace(commands=jnp.array([[[1.0, 2.0]], [[0.0, 0.0]]]))  # the last commands sent
    command = jnp.array([[2.0, 0.0, -1.0], [0.0, 0.0, 3.0]])  # a step of (1, -2) m/s, and none (vz is free)
    (r0, _), (r1, _) = (agent.reward(stepped, command, belief) for agent in (plain, smooth))
    np.testing.assert_allclose(np.asarray(r0) - np.asarray(r1), [0.5 * 5.0, 0.0], rtol=1e-6)
    with pytest.raises(ValueError, match="needs command_history >= 1"):
        registry.make_agent("ddpg", params, dataclasses.replace(registry.default_config("ddpg"), smoothness=0.5),
                            total_steps=1000)


def test_td3_target_takes_the_smaller_critic():
    batch = Transition(actor_obs=jnp.zeros((4, 1)), critic_obs=jnp.zeros((4, 1)), action=jnp.zeros((4, 2)),
                       reward=jnp.arange(4.0), discount=jnp.array([1.0, 1.0, 0.0, 1.0]),
                       next_actor_obs=jnp.zeros((4, 1)), next_critic_obs=jnp.zeros((4, 1)))
    critic = lambda p, x, a: p["w"] * jnp.ones(x.shape[0])  # noqa: E731
    actor = lambda p, x: jnp.zeros((x.shape[0], 2))  # noqa: E731
    params, target = {"w": jnp.array([1.0, 3.0])}, {"w": jnp.array([2.0, 5.0])}
    loss, q = td3_critic_loss(params, target, None, batch, jax.random.key(0), actor_apply=actor, critic_apply=critic,
                              gamma=0.5, noise=0.0, noise_clip=0.5)
    y = batch.reward + 0.5 * batch.discount * 2.0  # min(2, 5)
    assert float(loss) == pytest.approx(float(jnp.mean((1 - y) ** 2 + (3 - y) ** 2)))
    assert float(q) == 1.0


def test_td3_moves_the_actor_every_second_update():
    agent = registry.make_agent("td3", EnvParams(action_dims=3), total_steps=10_000)
    n, m = agent.policy.actor_input_size, critic_input_size(agent.policy, True)
    draws = jax.random.normal(jax.random.key(0), (64, 2 * n + 2 * m + 4))
    batch = Transition(draws[:, :n], draws[:, n:n + m], jnp.tanh(draws[:, -4:-2]), draws[:, -2], jnp.ones(64),
                       draws[:, n + m:2 * n + m], draws[:, 2 * n + m:2 * n + 2 * m])
    update = jax.jit(lambda state, key: agent.update(state, batch, key)[0])
    leaf = lambda p: np.asarray(jax.tree.leaves(p)[0])  # noqa: E731
    state = agent.init(jax.random.split(jax.random.key(3)))
    one = update(state, jax.random.key(1))
    two = update(one, jax.random.key(2))
    assert not np.array_equal(leaf(one.actor_params), leaf(state.actor_params))  # update 0 moves it
    np.testing.assert_array_equal(leaf(two.actor_params), leaf(one.actor_params))  # update 1 does not
    assert not np.array_equal(leaf(two.critic_params), leaf(one.critic_params))  # the critics always move
    assert leaf(state.critic_params).shape[0] == 2  # twin critics, stacked


# An easy setting: the UAV starts within 1 m of a slow linear or circular platform, sigma 0 or 1.
EASY = EnvParams(action_dims=3, trajectory=("linear", "circular"), noise_std=(0.0, 1.0), init_offset_max=1.0,
                 linear_speed=(1.0, 2.0), circle_speed=(1.0, 2.0))


# (algo, setting, agents, epochs, exploration decay in env steps, rise). Each row was set from
# five seeds' curves (`python tests/learning_curves.py ALGO`: the worst seed's rise after the row's
# epochs is in its comment; on the AMD EPYC development machine unless it says so), so that a seed or
# a processor that learns a little slower (floats differ from the first update) still passes. Where
# one seed in five never learned in time, the row trains three agents and asserts the best one's rise.
LEARNING = [
    # From its first epoch (FROM_FIRST_EPOCH): worst of five 0.879 from epoch 6 (at 3: 0.629; Intel Xeon).
    ("ddpg-vehicles", "train mix", 1, 14, 1_500_000, 0.5),
    # One seed of five still at 0 after 12 epochs; the others rose 1.0 by epoch 6-10.
    ("ddpg", "easy", 3, 10, 1_000_000, 0.5),
    ("ddpg-2d", "easy", 1, 16, 1_000_000, 0.5),  # worst of five 0.656 (at 10 epochs: 0.0)
    ("td3", "easy", 1, 16, 1_000_000, 0.5),  # worst of five 0.781 (at 10: 0.266)
    # On the easy setting ddpg-3d learned to climb out of reach of crashes in one seed of two.
    ("ddpg-3d", "train mix", 1, 50, 1_500_000, 0.5),  # worst of five 0.961 (at 40: 0.879, at 30: 0.062; Intel Xeon)
    ("dqn-single", "easy", 1, 18, 500_000, 0.5),  # worst of five 0.859 (at 12: 0.445)
    # dqn-multi's rewards x 0.01 learn slower at first.
    ("dqn-multi", "easy", 1, 24, 500_000, 0.3),  # worst of five 0.938 (at 18: 0.305)
]

# The algorithms that do not learn in a test's budget, and what was measured instead.
NOT_LEARNING = {
    # The paper's memoryless variant: on the easy setting nothing in 20 epochs (5 seeds); on the train mix the
    # worst of five seeds rose 0.004 in 60 epochs, one seed 0.527 after 52 (Intel Xeon); in 4 M env steps
    # nothing on any of three seeds (docs/comparison.md).
    "ddpg-faithful": "learns nothing in 4 M env steps",
}

CI_LEARNING = {"ddpg-vehicles"}  # the default's learning test runs in the slow tier; the rest nightly


# The residual actors: under them a tracker that lands on its own (the untrained actor's output is small), which
# their first updates, on a critic not yet trained, pull them off; the rise is from their first epoch, and they
# must also get back to the untrained landing.
FROM_FIRST_EPOCH = {"ddpg-vehicles"}


def learning_start(algo: str, curves):
    """Each agent's landing that a LEARNING row's rise is measured from: the untrained policy's, or with a
    tracker under the actor (FROM_FIRST_EPOCH) the first epoch's."""
    return curves[:, 1] if algo in FROM_FIRST_EPOCH else curves[:, 0]


def test_every_off_policy_algorithm_has_a_learning_test():
    off_policy = {name for name, algo in registry.ALGOS.items() if algo.family in registry.FAMILIES}
    assert off_policy == {algo for algo, *_ in LEARNING} | set(NOT_LEARNING)


@pytest.mark.parametrize("algo, setting, agents, epochs, decay, rise", [
    pytest.param(*row, marks=pytest.mark.slow if row[0] in CI_LEARNING else pytest.mark.nightly) for row in LEARNING])
def test_short_training_improves_landing(algo, setting, agents, epochs, decay, rise):
    """`agents` in one vmapped run of `epochs` x 25 600 env steps of the library's loop
    (training.fit): the best greedy landing at sigma 0 (after every epoch) rises well above the
    untrained policy's. The best of the evaluations, since these learners rise and fall early in a
    run (train.py keeps its best policy for that reason), and of the agents; "train mix" is
    train.py's trainer and training mix (for a residual actor, FROM_FIRST_EPOCH, the rise is over its first
    epoch's, and it gets back to the untrained landing)."""
    trainer, eval_env = learner(algo, setting, decay)
    curves = np.asarray(landing_curve(trainer, eval_env, epochs, num_seeds=agents))
    best = curves[:, 1:].max(axis=1)
    assert (best - learning_start(algo, curves)).max() > rise, curves
    if algo in FROM_FIRST_EPOCH:
        assert (best >= curves[:, 0] - 0.05).any(), curves


def learner(algo: str, setting: str, decay: int):
    """The trainer (256 envs, 100 steps an epoch) and evaluation env of a LEARNING row."""
    if setting == "easy":
        env = UAVLanding(EASY)
        return OffPolicyTrainer(env, registry.make_agent(algo, EASY, total_steps=decay), num_envs=256,
                                steps_per_epoch=100), env
    return build(dataclasses.replace(TrainArgs.defaults(algo), total_steps=decay))  # as train.py --algo sets it


def landing_curve(trainer, eval_env, epochs: int, seed: int = 0, num_seeds: int = 1) -> list:
    """Greedy landing at sigma 0 (64 episodes a trajectory, the same episodes each time) of the
    untrained policy and after each of `epochs` epochs: one list per agent."""
    grid = jax.jit(jax.vmap(lambda p: landing_grid(eval_env, trainer.controller(p, eval_env), jax.random.key(7),
                                                   (0.0,), 64).mean()))
    state = jax.jit(jax.vmap(trainer.init))(jax.random.split(jax.random.PRNGKey(seed), num_seeds))
    curve = [np.asarray(grid(trainer.policy_params(state)))]
    steps = epochs * loop.epochs(trainer, 0)[0]
    fit(trainer, eval_env, TrainArgs(total_steps=steps, num_seeds=num_seeds), state, evaluate=False,
        on_record=lambda record, state: curve.append(np.asarray(grid(trainer.policy_params(state)))))
    return np.stack(curve, axis=1).tolist()  # (agents, evaluations)


@pytest.mark.slow
def test_filtered_pid_lands_far_more_often_under_noise():
    evaluator = Evaluator({"pid": pid_controller, "pid-kf": pid_kf_controller}, 64, trajectories=("linear",))
    rate = {name: float(np.mean(evaluator.run(name, Condition("landing", 2.0))[0]["landed"] > 0))
            for name in ("pid", "pid-kf")}
    assert rate["pid-kf"] > rate["pid"] + 0.4, rate


COARSE = (-6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0)  # m/s, the absolute set before tuning


def test_dqn_action_sets():
    params = EnvParams(action_dims=3)
    single, multi = ActionSet("single", params, COARSE, False), ActionSet("multi", params, COARSE, False)
    assert single.sizes == {"q": 49 * 3} and multi.sizes == {"align": 49, "descend": 3}
    x = jnp.zeros(8).at[2].set(1.0)  # right over the platform, 5 m up
    low = EnvParams().vz_up_limits[0]  # -3 m/s: the actor-vertical unit of a descent
    # Joint index 3 * 45 + 2: vx = +6, vy = 0 m/s (horizontal index 6 * 7 + 3), land: descend at 3 m/s.
    np.testing.assert_allclose(single.action(jnp.array([3 * 45 + 2, 0]), x), [0.6, 0.0, -3.0 / -low], atol=1e-6)
    np.testing.assert_allclose(multi.action(jnp.array([45, 1]), x), [0.6, 0.0, -1.0 / -low], atol=1e-6)  # aligned
    assert float(multi.action(jnp.array([24, 2]), x.at[0].set(1.0))[2]) == 0.0  # 5 m off: altitude held
    lost_high = x.at[0].set(1.6).at[2].set(1.4)  # 8 m off (lost) at 7 m: climbs back down at 1 m/s
    assert float(multi.action(jnp.array([24, 2]), lost_high)[2]) == pytest.approx(-1.0 / -low)


def test_dqn_speeds_set_the_horizontal_actions():
    params = EnvParams(action_dims=3)
    assert ActionSet("multi", params, (-1.0, 0.0, 1.0)).sizes == {"align": 9, "descend": 3}
    # Relative speeds: offsets from the platform velocity the estimate holds (inputs 6, 7 / 5 m/s).
    x = jnp.zeros(8).at[2].set(1.0).at[6].set(0.6)  # the platform moves at +3 m/s in x
    relative = ActionSet("multi", params, (-1.0, 0.0, 1.0))
    np.testing.assert_allclose(relative.action(jnp.array([5, 0]), x)[:2], [0.3, 0.1], atol=1e-6)  # (0, +1) m/s more
    with pytest.raises(ValueError, match="speeds"):
        ActionSet("multi", params, (0.0, 20.0))
    with pytest.raises(ValueError, match="speeds"):
        DQNConfig(speeds=(1.0, 1.0), epsilon_decay_steps=1).validate()


def test_speed_shaping_pays_descending_not_hovering_low():
    """The landing reward's "height" shaping pays a UAV hovering low over the platform nearly what
    landing is worth; "speed" pays it no more than hovering high, so only descending and landing earn."""
    env = UAVLanding(EnvParams(action_dims=3))
    state = env.reset(jax.random.key(0))
    sim = state.pipeline_state

    def reward(height, vz, shaping):
        placed = sim.replace(uav_pos=sim.plat_pos.at[2].set(height), uav_vel=jnp.array([0.0, 0.0, vz]))
        stepped = env.step(state.replace(pipeline_state=placed), env.velocity_to_action(jnp.array([0.0, 0.0, vz])))
        return float(RewardSettings(descent_shaping=shaping).landing_reward(stepped, env.params))

    assert reward(0.5, 0.0, "height") > reward(4.5, 0.0, "height") + 5.0
    assert reward(0.5, 0.0, "speed") == pytest.approx(reward(4.5, 0.0, "speed"), abs=0.5)
    assert reward(2.0, -1.0, "speed") > reward(2.0, 0.0, "speed") + 5.0


def test_dqn_state_holds_only_q_networks_targets_and_their_optimiser():
    config = DQNConfig(hierarchy="multi", epsilon_decay_steps=1)
    agent = registry.make_agent("dqn-multi", EnvParams(action_dims=3), config)
    state = agent.init(jax.random.split(jax.random.key(0)))
    assert set(vars(state)) == {"q_params", "target_q_params", "opt_state"}
    assert set(state.q_params) == {"align", "descend"}
    assert agent.loss_names == ("q_loss", "q")
