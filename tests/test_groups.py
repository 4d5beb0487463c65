"""Envs grouped by trajectory (env/groups.py): the evaluator's episodes are flown bit for bit as
without groups, and a training batch keeps the mix's shares and every other draw."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax import EnvParams, UAVLanding
from uavland_jax.agents.ddpg import DDPGConfig
from uavland_jax.agents.off_policy import OffPolicyTrainer, ReplayConfig
from uavland_jax.agents.registry import make_agent
from uavland_jax.control import pid_controller
from uavland_jax.env import PAPER_TRAJECTORIES
from uavland_jax.env.groups import even_groups, slot_trajectories
from uavland_jax.evaluation.protocols import episode_batch
from uavland_jax.rollout import record_everything, rollout

MIX = dict(trajectory=PAPER_TRAJECTORIES, noise_std=(0.0, 2.0), window_len=(0, 50), dropout_prob=0.1)


def test_even_groups_cover_the_batch_in_order():
    assert even_groups(10, 4) == ((0, 2), (1, 3), (2, 2), (3, 3))
    assert even_groups(3, 4) == ((1, 1), (2, 1), (3, 1))  # an empty group is left out
    np.testing.assert_array_equal(slot_trajectories(even_groups(8, 4)), [0, 0, 1, 1, 2, 2, 3, 3])
    for n in (1, 5, 256, 4097):
        assert sum(size for _, size in even_groups(n, 4)) == n


@pytest.mark.slow
@pytest.mark.parametrize("action_dims", [2, 3])
def test_grouped_rollout_flies_the_same_episodes_bit_for_bit(action_dims):
    env = UAVLanding(EnvParams(action_dims=action_dims, **MIX))
    per = 6
    trajectory = jnp.repeat(jnp.arange(4), per)  # the evaluator's trajectory-major layout
    episodes = episode_batch(env.params, trajectory, 2.0, 0, 50, jnp.linspace(0.0, 1.0, 4 * per))
    controller = pid_controller(env)

    def run(groups):
        return rollout(env, controller, jax.random.key(3), 4 * per, 200, episodes, record_everything, groups=groups)

    plain = jax.jit(lambda: run(None))()
    grouped = jax.jit(lambda: run(tuple((t, per) for t in range(4))))()
    for name in plain:
        np.testing.assert_array_equal(grouped[name], plain[name], err_msg=name)
    assert np.asarray(plain["platform_clipped"]).sum() > 0 or np.ptp(np.asarray(plain["plat_pos"])) > 1.0


def test_a_grouped_training_batch_keeps_the_mix_and_every_other_draw():
    env = UAVLanding(EnvParams(action_dims=3, task=("landing", "tracking"), wind_speed=(0.0, 4.0), **MIX))
    n = 400
    groups = even_groups(n, 4)
    seeds = jax.random.bits(jax.random.key(0), (n,), jnp.uint32)
    plain = jax.jit(env.vreset_from_seed)(seeds)
    grouped = jax.jit(lambda s: env.vreset_from_seed(s, None, groups))(seeds)
    shares = np.bincount(np.asarray(grouped.pipeline_state.episode.trajectory), minlength=4) / n
    np.testing.assert_array_equal(shares, [0.25] * 4)  # the mix's uniform draw, held by the slots
    a, b = plain.pipeline_state.episode, grouped.pipeline_state.episode
    for field in ("noise_std", "window_len", "window_start", "task", "wind", "gust_std", "gust_tau"):
        np.testing.assert_array_equal(getattr(b, field), getattr(a, field), err_msg=field)
    # Where the mix's own draw picked the slot's trajectory, the whole episode is the same.
    same = np.asarray(a.trajectory) == np.asarray(b.trajectory)
    assert 50 < same.sum() < n
    for x, y in zip(jax.tree.leaves(plain), jax.tree.leaves(grouped)):
        np.testing.assert_array_equal(np.asarray(y)[same], np.asarray(x)[same])


@pytest.mark.slow
def test_the_trainer_keeps_each_slot_on_its_group_with_fresh_seeds():
    env = UAVLanding(EnvParams(action_dims=3, **MIX))
    agent = make_agent("ddpg", env.params, DDPGConfig(explore_decay_steps=1_000_000))
    replay = ReplayConfig(batch_size=16, buffer_size=2048, warmup=16, updates_per_step=1)
    trainer = OffPolicyTrainer(env, agent, num_envs=12, steps_per_epoch=600, replay=replay, trajectory_groups=True)
    state, stats = jax.jit(trainer.epoch)(jax.jit(trainer.init)(jax.random.key(0)))
    sim = state.runner.env_state.pipeline_state
    assert int(stats["episodes"]) >= 12  # max_steps: every slot ended an episode and started another
    np.testing.assert_array_equal(sim.episode.trajectory, slot_trajectories(even_groups(12, 4)))
    assert len(set(np.asarray(sim.seed).tolist())) == 12  # every slot's episode has its own stream
    assert OffPolicyTrainer(env, agent, 12, 10, replay).groups is None  # off by default
