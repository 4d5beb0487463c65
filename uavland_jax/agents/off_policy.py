"""The off-policy loop that every learner here shares: env stepping, perception, auto-reset, replay
writes, the update scan and keep-best, around an `Agent` of pure functions.

`OffPolicyTrainer.epoch` is a `lax.scan` over vectorised env steps; each step perceives (the
hybrid policy's filter), lets the agent act with exploration, steps the envs, resets finished
ones from fresh seeds, writes the transitions into a flashbax replay buffer and runs
`updates_per_step` agent updates on uniform minibatches. Every function is pure over a
`TrainState`, so `jax.vmap` trains several seeds at once. With a `mesh`, the envs and each
minibatch are split over its devices (gradients all-reduced, see parallel.py); the replay buffer
and the networks are replicated. A new off-policy algorithm is one agent module (see
agents/ddpg/agent.py and agents/dqn.py) and one line in agents/registry.py.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import flashbax
import jax
import jax.numpy as jnp
from flax import struct

from uavland_jax.agents.critic_state import critic_input_size, critic_state_input
from uavland_jax.checks import require
from uavland_jax.control.base import Controller
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.env import random
from uavland_jax.env.groups import even_groups
from uavland_jax.env.uav_landing import UAVLanding
from uavland_jax.parallel import require_divisible, shard_batch


class Agent(NamedTuple):
    """What an off-policy algorithm brings to the loop: its perception and pure functions over
    its own learner state (networks, targets, optimiser states). Batched arguments carry a
    leading env (or minibatch) axis."""

    policy: HybridStrategy  # how readings become the actor's input and actions become commands
    init: Callable  # (two PRNG keys) -> learner state
    explore: Callable  # (state, actor inputs, beliefs, tasks, env_steps, key) -> (commands, stored actions)
    greedy: Callable  # (policy params, one actor input) -> the action the policy flies, no exploration
    policy_params: Callable  # state -> the parameters `greedy` takes (kept by keep-best, evaluated)
    reward: Callable  # (stepped env states, commands flown, beliefs they were flown from) -> (rewards, discounts)
    update: Callable  # (state, minibatch of Transitions, key) -> (state, {loss name: scalar})
    loss_names: tuple[str, ...]  # the keys `update` reports
    stored_action_size: int  # width of the actions the replay buffer keeps
    reward_size: int | None = None  # width of rewards and discounts (None: scalars)
    critic_sees_state: bool = False  # transitions carry the true state beside the actor input (training only)


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    """The loop's replay and update schedule."""

    batch_size: int = 256
    """uniform minibatch from the replay buffer"""
    buffer_size: int = 200_000
    """replay capacity, transitions"""
    warmup: int = 10_000
    """transitions in the replay buffer before the first update"""
    updates_per_step: int = 8
    """gradient updates per vectorised env step"""

    def validate(self, num_envs: int) -> None:
        require(self.batch_size >= 1, f"batch_size must be positive, got {self.batch_size}")
        require(self.buffer_size >= max(self.batch_size, num_envs),
                "buffer_size must hold a batch and one step of every env")
        require(self.warmup >= self.batch_size, "warmup must be at least batch_size")
        require(self.warmup <= self.buffer_size, "warmup must not exceed buffer_size")
        require(self.updates_per_step >= 0, "updates_per_step must be >= 0")


@struct.dataclass
class Transition:
    actor_obs: jax.Array
    critic_obs: jax.Array  # the actor input, after the true state when the critic sees it
    action: jax.Array  # the action actually flown, as the agent stores it
    reward: jax.Array
    discount: jax.Array  # 0 where the next state ends the episode's value, else 1
    next_actor_obs: jax.Array
    next_critic_obs: jax.Array


@struct.dataclass
class RunnerState:
    """The envs being stepped, what the policy believes about each, and the loop's clock."""

    env_state: object  # brax State, batched over envs
    belief: object  # KalmanState, batched over envs
    episode_return: jax.Array  # (num_envs,) Eq. 3's return so far of each running episode
    key: jax.Array  # raw uint32 PRNG key (checkpoint-friendly)
    env_steps: jax.Array  # int32, env steps taken (all envs)


@struct.dataclass
class BestPolicy:
    params: object  # the policy parameters that scored best in the periodic evaluation so far
    score: jax.Array  # float32, their score (-1 before the first evaluation)


@struct.dataclass
class TrainState:
    agent: object  # the agent's learner state
    buffer: flashbax.buffers.trajectory_buffer.TrajectoryBufferState
    runner: RunnerState
    best: BestPolicy


class OffPolicyTrainer:
    """`agent` learning over `num_envs` parallel envs of `env` (action_dims=3; the policy gives vz)."""

    def __init__(self, env: UAVLanding, agent: Agent, num_envs: int, steps_per_epoch: int,
                 replay: ReplayConfig = ReplayConfig(), mesh=None, trajectory_groups: bool = False):
        require(env.params.action_dims == 3, "the trainer needs an env with action_dims=3 (the policy gives vz)")
        require(num_envs >= 1 and steps_per_epoch >= 1, "num_envs and steps_per_epoch must be positive")
        replay.validate(num_envs)
        require_divisible(num_envs, mesh, "num_envs")
        require_divisible(replay.batch_size, mesh, "batch_size")
        self.env, self.agent, self.replay, self.mesh = env, agent, replay, mesh
        self.num_envs, self.steps_per_epoch = num_envs, steps_per_epoch
        self.policy = agent.policy
        self.buffer = flashbax.make_item_buffer(
            max_length=replay.buffer_size, min_length=replay.warmup, sample_batch_size=replay.batch_size,
            add_batches=True)
        self.critic_input_size = critic_input_size(self.policy, agent.critic_sees_state)
        # Env slots grouped by trajectory (env/groups.py): each slot flies its group's trajectory
        # from episode to episode and computes only it (one device; the mix's shares held by slots).
        num_trajectories = len(env.trajectory_names)
        self.groups = even_groups(num_envs, num_trajectories) if (
            trajectory_groups and num_trajectories > 1 and (mesh is None or mesh.size == 1)) else None

    # What the networks see.
    def _actor_inputs(self, belief):
        return jax.vmap(self.policy.actor_input)(belief)

    def _critic_inputs(self, env_state, actor_inputs):
        if not self.agent.critic_sees_state:
            return actor_inputs
        true_state = jax.vmap(lambda sim: critic_state_input(sim, self.policy.params))(env_state.pipeline_state)
        return jnp.concatenate([true_state, actor_inputs], axis=-1)

    def _reset(self, seeds):
        state = shard_batch(self.env.vreset_from_seed(shard_batch(seeds, self.mesh), None, self.groups), self.mesh)
        return state, shard_batch(jax.vmap(self.policy.perceive_first)(state.obs), self.mesh)

    def init(self, key) -> TrainState:
        keys = jax.random.split(key, 4)  # two for the agent's networks, one for the envs, one carried
        agent_state = self.agent.init(keys[:2])
        env_state, belief = self._reset(jax.random.bits(keys[2], (self.num_envs,), jnp.uint32))
        n = self.policy.actor_input_size
        reward_shape = () if self.agent.reward_size is None else (self.agent.reward_size,)
        example = Transition(
            actor_obs=jnp.zeros(n), critic_obs=jnp.zeros(self.critic_input_size),
            action=jnp.zeros(self.agent.stored_action_size), reward=jnp.zeros(reward_shape),
            discount=jnp.zeros(reward_shape), next_actor_obs=jnp.zeros(n),
            next_critic_obs=jnp.zeros(self.critic_input_size))
        runner = RunnerState(env_state=env_state, belief=belief,
                             episode_return=shard_batch(jnp.zeros(self.num_envs), self.mesh),
                             key=keys[3], env_steps=jnp.zeros((), jnp.int32))
        best = BestPolicy(params=self.agent.policy_params(agent_state), score=jnp.float32(-1.0))
        return TrainState(agent=agent_state, buffer=self.buffer.init(example), runner=runner, best=best)

    def _act_and_step(self, ts: TrainState, key):
        """One vectorised env step with exploration; returns the new runner pieces, the transitions and stats."""
        r = ts.runner
        env_state, belief = r.env_state, r.belief
        actor_in = self._actor_inputs(belief)
        critic_in = self._critic_inputs(env_state, actor_in)
        command, action = self.agent.explore(ts.agent, actor_in, belief, env_state.pipeline_state.episode.task,
                                             r.env_steps, key)
        stepped = self.env.vstep(env_state, jax.vmap(self.env.velocity_to_action)(command), self.groups)
        next_belief = jax.vmap(self.policy.perceive)(belief, command, stepped.obs)
        next_actor_in = self._actor_inputs(next_belief)
        next_critic_in = self._critic_inputs(stepped, next_actor_in)

        ended = stepped.done > 0
        reward, discount = self.agent.reward(stepped, command, belief)
        transition = Transition(actor_in, critic_in, action, reward, discount, next_actor_in, next_critic_in)

        # Auto-reset from a fresh seed (Brax's AutoResetWrapper would replay the same episode).
        fresh_state, fresh_belief = self._reset(random.hash32(stepped.pipeline_state.seed + jnp.uint32(0x9E3779B9)))
        pick = lambda new, old: jnp.where(ended.reshape(ended.shape + (1,) * (old.ndim - 1)), new, old)  # noqa: E731
        env_state = shard_batch(jax.tree.map(pick, fresh_state, stepped), self.mesh)
        belief = shard_batch(jax.tree.map(pick, fresh_belief, next_belief), self.mesh)

        episode_return = r.episode_return + stepped.reward  # Eq. 3's return, whatever the agent learns from
        stats = dict(
            reward=stepped.reward.mean(), episodes=ended.sum(), landed=stepped.metrics["success"].sum(),
            crashed=stepped.metrics["crash"].sum(), return_sum=jnp.where(ended, episode_return, 0.0).sum())
        episode_return = jnp.where(ended, 0.0, episode_return)
        return env_state, belief, episode_return, transition, stats

    def _update(self, carry, key):
        """One agent update from a uniform minibatch, split over the mesh's devices."""
        agent_state, buffer = carry
        batch = shard_batch(self.buffer.sample(buffer, key).experience, self.mesh)
        agent_state, losses = self.agent.update(agent_state, batch, key)
        return (agent_state, buffer), losses

    def _train_step(self, ts: TrainState, _):
        key, key_act, key_update = jax.random.split(ts.runner.key, 3)
        env_state, belief, episode_return, transition, stats = self._act_and_step(ts, key_act)
        runner = RunnerState(env_state=env_state, belief=belief, episode_return=episode_return, key=key,
                             env_steps=ts.runner.env_steps + self.num_envs)
        buffer = self.buffer.add(ts.buffer, transition)

        def updates(agent_state):
            keys = jax.random.split(key_update, self.replay.updates_per_step)
            (agent_state, _), losses = jax.lax.scan(self._update, (agent_state, buffer), keys)
            return agent_state, dict(jax.tree.map(jnp.mean, losses), updated=jnp.float32(1))

        def no_update(agent_state):
            return agent_state, dict({k: jnp.float32(0) for k in self.agent.loss_names}, updated=jnp.float32(0))

        agent_state, losses = jax.lax.cond(self.buffer.can_sample(buffer) & (self.replay.updates_per_step > 0),
                                           updates, no_update, ts.agent)
        return ts.replace(agent=agent_state, buffer=buffer, runner=runner), dict(stats, **losses)

    def epoch(self, ts: TrainState):
        """steps_per_epoch training steps. Returns the state and the epoch's summed/averaged stats."""
        ts, stats = jax.lax.scan(self._train_step, ts, None, length=self.steps_per_epoch)
        summed = {k: stats[k].sum() for k in ("episodes", "landed", "crashed", "return_sum")}
        n = jnp.maximum(stats["updated"].sum(), 1.0)  # average the losses over steps that updated
        averaged = {k: (stats["updated"] * stats[k]).sum() / n for k in self.agent.loss_names}
        return ts, dict(summed, **averaged, reward=stats["reward"].mean())

    def policy_params(self, ts: TrainState):
        return self.agent.policy_params(ts.agent)

    def keep_best(self, ts: TrainState, score) -> TrainState:
        """Remembers the current policy if `score` (e.g. mean landing success) beats the best so far.
        A policy can degrade late in a run; evaluation episodes pick the one to keep."""
        better = score > ts.best.score
        params = jax.tree.map(lambda new, old: jnp.where(better, new, old), self.policy_params(ts), ts.best.params)
        return ts.replace(best=BestPolicy(params=params, score=jnp.maximum(score, ts.best.score)))

    def controller(self, policy_params, env: UAVLanding | None = None) -> Controller:
        """The greedy policy (no exploration) as a Controller for rollouts on `env` (default: the trainer's)."""
        env = env if env is not None else self.env
        return hybrid_controller(env, self.policy, lambda x: self.agent.greedy(policy_params, x))
