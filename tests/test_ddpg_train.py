"""The off-policy loop with the DDPG agent: replay alignment, one compilation, determinism, keep-best, terminals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import tiny_args
from uavland_jax import UAVLanding
from uavland_jax.agents.ddpg import DDPGConfig
from uavland_jax.agents.off_policy import OffPolicyTrainer, ReplayConfig, Transition
from uavland_jax.agents.registry import make_agent
from uavland_jax.training import build, fit


def small_trainer(replay=ReplayConfig(buffer_size=4096, warmup=256, batch_size=64, updates_per_step=2), **config):
    env = UAVLanding(task="landing", action_dims=3, trajectory="linear")
    agent = make_agent("ddpg", env.params, DDPGConfig(explore_decay_steps=10_000, **config))
    return OffPolicyTrainer(env, agent, num_envs=16, steps_per_epoch=10, replay=replay)


def test_replay_wraps_and_keeps_transitions_aligned():
    trainer = small_trainer(ReplayConfig(buffer_size=1000, warmup=64, batch_size=64))
    n_in, n_crit = trainer.policy.actor_input_size, trainer.critic_input_size

    def transition(i):  # every field encodes the transition's index i
        i = jnp.asarray(i, jnp.float32)
        return Transition(jnp.full(n_in, i), jnp.full(n_crit, i), jnp.full(2, i), i, i, jnp.full(n_in, i + 1),
                          jnp.full(n_crit, i + 1))

    buffer = trainer.buffer.init(transition(0))
    add = jax.jit(trainer.buffer.add)
    for step in range(100):  # 1600 transitions into 1000 slots
        buffer = add(buffer, jax.vmap(transition)(jnp.arange(16) + 16 * step))
    assert bool(buffer.is_full)
    sample = jax.jit(trainer.buffer.sample)(buffer, jax.random.key(0)).experience
    idx = np.asarray(sample.reward)
    for field in (sample.actor_obs, sample.critic_obs, sample.action):
        np.testing.assert_array_equal(np.asarray(field), np.broadcast_to(idx[:, None], field.shape))
    np.testing.assert_array_equal(np.asarray(sample.next_actor_obs)[:, 0], idx + 1)
    assert idx.min() >= 600  # only the last 1000 survive the wrap
    assert len(np.unique(idx)) > 1


@pytest.mark.slow
def test_epoch_compiles_once():
    trainer = small_trainer()
    traces = []

    def counted(ts):
        traces.append(1)
        return trainer.epoch(ts)

    epoch = jax.jit(counted, donate_argnums=0)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    for _ in range(4):  # the updates switch on during these epochs
        state, stats = epoch(state)
    assert len(traces) == 1
    assert int(state.agent.updates) > 0


def run_epochs(trainer, seeds, epochs):
    """The state after `epochs` epochs from each seed (one compilation for all)."""
    init, epoch = jax.jit(trainer.init), jax.jit(trainer.epoch, donate_argnums=0)
    states = []
    for seed in seeds:
        state = init(jax.random.PRNGKey(seed))
        for _ in range(epochs):
            state, _ = epoch(state)
        states.append(state)
    return states


@pytest.mark.slow
def test_same_seed_same_result_and_other_seed_differs():
    trainer = small_trainer()
    a, b, c = run_epochs(trainer, (0, 0, 1), 3)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):  # the whole state: learner, buffer, runner
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(jax.tree.leaves(a.agent.actor_params)[0], jax.tree.leaves(c.agent.actor_params)[0])


@pytest.mark.nightly
def test_seeds_vmap_into_independent_agents(tmp_path):
    """--num-seeds 2 through the library's loop: two agents in one vmapped jit, each its own."""
    args = tiny_args(tmp_path / "run", "--num-seeds", "2")
    records = []
    result = fit(*build(args), args, evaluate=False, on_record=lambda record, _: records.append(record))
    kernel = result.state.agent.actor_params["params"]["fc1"]["kernel"]
    assert kernel.shape[0] == 2 and not np.allclose(kernel[0], kernel[1])
    assert len(records) == 4 and len(result.best) == 2


def test_keep_best_remembers_the_best_scoring_actor():
    trainer = small_trainer()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    first = state.agent.actor_params
    state = trainer.keep_best(state, jnp.float32(0.5))
    moved = state.replace(agent=state.agent.replace(actor_params=jax.tree.map(lambda x: x + 1.0, first)))
    worse = trainer.keep_best(moved, jnp.float32(0.4))
    np.testing.assert_array_equal(jax.tree.leaves(worse.best.params)[0], jax.tree.leaves(first)[0])
    better = trainer.keep_best(moved, jnp.float32(0.6))
    np.testing.assert_array_equal(jax.tree.leaves(better.best.params)[0], jax.tree.leaves(first)[0] + 1.0)
    assert float(better.best.score) == np.float32(0.6)


@pytest.mark.slow
@pytest.mark.parametrize("terminal, crash_discount, landing_discount",
                         [("crash", 0, 1), ("both", 0, 0), ("none", 1, 1)])
def test_which_episode_ends_stop_bootstrapping(terminal, crash_discount, landing_discount):
    trainer = small_trainer(terminal=terminal)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    sim = state.runner.env_state.pipeline_state
    # Env 0 skims the ground 3 m from the platform (a crash next step), env 1 sits just above it (a landing).
    uav = sim.uav_pos.at[0].set(sim.plat_pos[0] + jnp.array([3.0, 0.0, 0.001]))
    uav = uav.at[1].set(sim.plat_pos[1] + jnp.array([0.0, 0.0, 0.05]))
    runner = state.runner.replace(env_state=state.runner.env_state.replace(pipeline_state=sim.replace(uav_pos=uav)))
    state = state.replace(runner=runner)
    _, _, _, transition, stats = jax.jit(trainer._act_and_step)(state, jax.random.key(1))
    assert int(stats["crashed"]) >= 1 and int(stats["landed"]) >= 1
    np.testing.assert_array_equal(np.asarray(transition.discount)[:2], [crash_discount, landing_discount])
