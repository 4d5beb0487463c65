"""Functional DDPG for the hybrid strategy: one jittable training epoch and a landing evaluation.

`Trainer.epoch` is a `lax.scan` over vectorised env steps; each step acts (actor plus Eq. 6's
decaying Gaussian noise, Table 2 for the vertical), steps the envs, resets finished ones, writes
the transitions into a flashbax replay buffer and runs `updates_per_step` DDPG updates. Every
function here is pure over a `TrainState`, so `jax.vmap` trains several seeds at once. With a
`mesh`, the envs and each minibatch are split over its devices (gradients all-reduced, see
parallel.py); the replay buffer and the networks are replicated.
"""

from __future__ import annotations

import dataclasses

import flashbax
import jax
import jax.numpy as jnp
import optax
from flax import struct

from uavland_jax.agents.ddpg.losses import actor_loss, critic_loss, soft_update, td3_critic_loss
from uavland_jax.agents.ddpg.networks import Actor, Critic
from uavland_jax.control.base import Controller
from uavland_jax.control.hybrid import CRITIC_STATE_SIZE, HybridPolicy, critic_state_input, hybrid_controller
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env import random
from uavland_jax.env.params import LANDING, TRACKING
from uavland_jax.env.uav_landing import EpisodeParams, UAVLanding
from uavland_jax.evaluation.metrics import episode_metrics
from uavland_jax.parallel import require_divisible, shard_batch
from uavland_jax.rollout import rollout


TERMINALS = ("none", "crash", "both")
REWARDS = ("env", "landing")
# The "landing" reward (for a vertical the actor flies; see the README): Eq. 3, plus up to 10 a
# step for being low while aligned, a landing bonus worth tracking at 20 a step for ever at
# gamma 0.95, and a crash penalty.
DESCENT_REWARD, LANDING_BONUS, CRASH_PENALTY = 10.0, 400.0, 100.0


@dataclasses.dataclass(frozen=True)
class DDPGConfig:
    """Hyperparameters of DDPG (§3.2) and of what the actor and critic see."""

    hidden: int = 30  # width of FC1 and FC3 (Table 1; Appendix C also uses 24 and 36)
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.99  # discount per 0.05 s step: a 5 s horizon
    tau: float = 0.005  # soft target update (Eq. 9)
    batch_size: int = 256
    buffer_size: int = 200_000  # transitions
    warmup: int = 10_000  # transitions in the buffer before the first update
    updates_per_step: int = 1  # gradient updates per vectorised env step
    explore_std_start: float = 0.3  # Eq. 6: Gaussian action noise, in units of the [-1, 1] action
    explore_std_end: float = 0.05
    explore_decay_steps: int = 1_000_000  # env steps over which the noise decays linearly
    filter: str = "kalman"  # what the actor and rules read: "kalman" or "none" (raw, the paper)
    asymmetric: bool = True  # the critic also sees the true state (training only)
    vertical_priority: bool = True  # horizontal commands leave Table 2's vz its acceleration (hybrid.py)
    terminal: str = "crash"  # which episode ends stop bootstrapping: "none", "crash", "both" (see docs/modelling.md)
    vertical: str = "rules"  # who flies vz: Table 2 "rules", a "fixed" descent when aligned, the "actor" (hybrid.py)
    reward: str = "env"  # "env" (Eq. 3) or "landing" (Eq. 3 with descent shaping, landing bonus, crash penalty)
    twin_critics: bool = False  # TD3: two critics, the target takes their minimum
    policy_delay: int = 1  # TD3: actor and target updates every policy_delay critic updates
    target_noise: float = 0.0  # TD3: std of the clipped noise on the target action (policy smoothing)
    target_noise_clip: float = 0.5

    def validate(self, num_envs: int) -> None:
        def require(ok, message):
            if not ok:
                raise ValueError(message)

        require(self.terminal in TERMINALS, f"terminal must be one of {TERMINALS}, got {self.terminal!r}")
        require(self.reward in REWARDS, f"reward must be one of {REWARDS}, got {self.reward!r}")
        require(self.policy_delay >= 1, f"policy_delay must be positive, got {self.policy_delay}")
        require(self.target_noise >= 0 and self.target_noise_clip >= 0, "target noise must be >= 0")
        require(self.hidden >= 1, f"hidden must be positive, got {self.hidden}")
        require(self.actor_lr > 0 and self.critic_lr > 0, "learning rates must be positive")
        require(0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}")
        require(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
        require(self.batch_size >= 1, f"batch_size must be positive, got {self.batch_size}")
        require(self.buffer_size >= max(self.batch_size, num_envs), "buffer_size must hold a batch and one step of every env")
        require(self.warmup >= self.batch_size, "warmup must be at least batch_size")
        require(self.warmup <= self.buffer_size, "warmup must not exceed buffer_size")
        require(self.updates_per_step >= 0, "updates_per_step must be >= 0")
        require(self.explore_std_start >= 0 and self.explore_std_end >= 0, "exploration noise must be >= 0")
        require(self.explore_decay_steps >= 1, "explore_decay_steps must be positive")


@struct.dataclass
class Transition:
    actor_obs: jax.Array
    critic_obs: jax.Array
    action: jax.Array  # the horizontal action actually flown, in [-1, 1]^2
    reward: jax.Array
    discount: jax.Array  # 0 where the next state ends the episode's value, else 1
    next_actor_obs: jax.Array
    next_critic_obs: jax.Array


@struct.dataclass
class TrainState:
    actor_params: dict
    critic_params: dict
    target_actor_params: dict
    target_critic_params: dict
    actor_opt_state: optax.OptState
    critic_opt_state: optax.OptState
    buffer: flashbax.buffers.trajectory_buffer.TrajectoryBufferState
    env_state: object  # brax State, batched over envs
    belief: object  # KalmanState, batched over envs
    episode_return: jax.Array  # (num_envs,) return so far of each running episode
    key: jax.Array  # raw uint32 PRNG key (checkpoint-friendly)
    env_steps: jax.Array  # int32, env steps taken (all envs)
    updates: jax.Array  # int32, gradient updates done
    best_actor_params: dict  # the actor that scored best in the periodic evaluation so far
    best_score: jax.Array  # float32, its score (-1 before the first evaluation)


class Trainer:
    """DDPG over `num_envs` parallel envs of `env` (landing, tracking or both mixed, action_dims=3)."""

    def __init__(self, env: UAVLanding, config: DDPGConfig, num_envs: int, steps_per_epoch: int,
                 kalman: KalmanConfig = KalmanConfig(), mesh=None):
        if env.params.action_dims != 3:
            raise ValueError("the trainer needs an env with action_dims=3 (the rules give vz outside the env)")
        if num_envs < 1 or steps_per_epoch < 1:
            raise ValueError("num_envs and steps_per_epoch must be positive")
        config.validate(num_envs)
        require_divisible(num_envs, mesh, "num_envs")
        require_divisible(config.batch_size, mesh, "batch_size")
        self.env, self.config, self.num_envs, self.steps_per_epoch = env, config, num_envs, steps_per_epoch
        self.mesh = mesh
        self.policy = HybridPolicy(env.params, filter=config.filter, kalman=kalman,
                                   vertical_priority=config.vertical_priority, vertical=config.vertical)
        self.action_size = self.policy.action_size
        self.actor = Actor(hidden=config.hidden, action_size=self.action_size)
        self.critic = Critic(hidden=config.hidden)
        self.actor_opt = optax.adam(config.actor_lr)
        self.critic_opt = optax.adam(config.critic_lr)
        self.buffer = flashbax.make_item_buffer(
            max_length=config.buffer_size, min_length=config.warmup, sample_batch_size=config.batch_size, add_batches=True)
        self.critic_input_size = self.policy.actor_input_size + (CRITIC_STATE_SIZE if config.asymmetric else 0)

    # What the networks see.
    def _actor_inputs(self, belief):
        return jax.vmap(self.policy.actor_input)(belief)

    def _critic_inputs(self, env_state, actor_inputs):
        if not self.config.asymmetric:
            return actor_inputs
        return jnp.concatenate([jax.vmap(critic_state_input)(env_state.pipeline_state), actor_inputs], axis=-1)

    def _reset(self, seeds):
        state = shard_batch(jax.vmap(self.env.reset_from_seed)(shard_batch(seeds, self.mesh)), self.mesh)
        return state, shard_batch(jax.vmap(self.policy.perceive_first)(state.obs), self.mesh)

    # What a subclass with other networks or actions (agents/dqn.py) overrides.
    stored_action_size = None  # the replay buffer's action width (None: the actor's action size)
    reward_size = None  # the reward and discount width (None: scalars)

    def _init_actor(self, key):
        return self.actor.init(key, jnp.zeros(self.policy.actor_input_size))

    def _init_critic(self, key):
        init_critic = lambda k: self.critic.init(k, jnp.zeros(self.critic_input_size), jnp.zeros(self.action_size))  # noqa: E731
        return jax.vmap(init_critic)(jax.random.split(key)) if self.config.twin_critics else init_critic(key)

    def init(self, key) -> TrainState:
        key_actor, key_critic, key_env, key = jax.random.split(key, 4)
        actor_params, critic_params = self._init_actor(key_actor), self._init_critic(key_critic)
        env_state, belief = self._reset(jax.random.bits(key_env, (self.num_envs,), jnp.uint32))
        n, reward_shape = self.policy.actor_input_size, () if self.reward_size is None else (self.reward_size,)
        example = Transition(
            actor_obs=jnp.zeros(n), critic_obs=jnp.zeros(self.critic_input_size),
            action=jnp.zeros(self.stored_action_size or self.action_size),
            reward=jnp.zeros(reward_shape), discount=jnp.zeros(reward_shape), next_actor_obs=jnp.zeros(n),
            next_critic_obs=jnp.zeros(self.critic_input_size))
        return TrainState(
            actor_params=actor_params, critic_params=critic_params,
            target_actor_params=actor_params, target_critic_params=critic_params,
            actor_opt_state=self.actor_opt.init(actor_params), critic_opt_state=self.critic_opt.init(critic_params),
            buffer=self.buffer.init(example), env_state=env_state, belief=belief,
            episode_return=shard_batch(jnp.zeros(self.num_envs), self.mesh), key=key,
            env_steps=jnp.zeros((), jnp.int32), updates=jnp.zeros((), jnp.int32),
            best_actor_params=actor_params, best_score=jnp.float32(-1.0))

    def explore_std(self, env_steps):
        c = self.config
        frac = jnp.minimum(env_steps / c.explore_decay_steps, 1.0)
        return c.explore_std_start + frac * (c.explore_std_end - c.explore_std_start)

    def _explore(self, ts: TrainState, actor_in, belief, mode, key):
        """(velocity commands, actions to store): Eq. 6's Gaussian noise on the actor's action;
        `mode` is each env's task (protocol: the vertical holds the altitude when tracking)."""
        action = self.actor.apply(ts.actor_params, actor_in)
        noise = self.explore_std(ts.env_steps) * jax.random.normal(key, action.shape)
        action = jnp.clip(action + noise, -1.0, 1.0)
        command = jax.vmap(self.policy.command)(action, belief, mode)
        return command, jax.vmap(self.policy.executed_action)(command)

    def _reward_and_discount(self, stepped):
        # The time limit never stops bootstrapping; a crash ends all future reward; a landing may
        # count as continued tracking (the actor flies only the horizontal).
        crash, landing = stepped.metrics["crash"], stepped.metrics["success"]
        terminal = {"none": 0.0 * crash, "crash": crash, "both": crash + landing}[self.config.terminal]
        reward = stepped.reward if self.config.reward == "env" else self._landing_reward(stepped)
        return reward, 1.0 - terminal

    def _act_and_step(self, ts: TrainState, key):
        """One vectorised env step with exploration; returns the new state pieces, the transitions and stats."""
        env_state, belief = ts.env_state, ts.belief
        actor_in = self._actor_inputs(belief)
        critic_in = self._critic_inputs(env_state, actor_in)
        command, action = self._explore(ts, actor_in, belief, env_state.pipeline_state.episode.mode, key)
        stepped = jax.vmap(self.env.step)(env_state, jax.vmap(self.env.velocity_to_action)(command))
        next_belief = jax.vmap(self.policy.perceive)(belief, command, stepped.obs)
        next_actor_in = self._actor_inputs(next_belief)
        next_critic_in = self._critic_inputs(stepped, next_actor_in)

        ended = stepped.done > 0
        reward, discount = self._reward_and_discount(stepped)
        transition = Transition(actor_in, critic_in, action, reward, discount, next_actor_in, next_critic_in)

        # Auto-reset from a fresh seed (Brax's AutoResetWrapper would replay the same episode).
        fresh_state, fresh_belief = self._reset(random.hash32(stepped.pipeline_state.seed + jnp.uint32(0x9E3779B9)))
        pick = lambda new, old: jnp.where(ended.reshape(ended.shape + (1,) * (old.ndim - 1)), new, old)  # noqa: E731
        env_state = shard_batch(jax.tree.map(pick, fresh_state, stepped), self.mesh)
        belief = shard_batch(jax.tree.map(pick, fresh_belief, next_belief), self.mesh)

        episode_return = ts.episode_return + stepped.reward  # Eq. 3's return, whatever the agent learns from
        stats = dict(
            reward=stepped.reward.mean(), episodes=ended.sum(), landed=stepped.metrics["success"].sum(),
            crashed=stepped.metrics["crash"].sum(), return_sum=jnp.where(ended, episode_return, 0.0).sum())
        episode_return = jnp.where(ended, 0.0, episode_return)
        return env_state, belief, episode_return, transition, stats

    def _landing_reward(self, stepped):
        m, p = stepped.metrics, self.env.params
        low = 1.0 - jnp.clip(m["height"] / p.start_altitude, 0.0, 1.0)
        return (stepped.reward + DESCENT_REWARD * (m["dist"] < p.land_dist) * low
                + LANDING_BONUS * m["success"] - CRASH_PENALTY * m["crash"])

    def _sample(self, ts: TrainState, key) -> Transition:
        """A uniform minibatch, split over the mesh's devices."""
        return shard_batch(self.buffer.sample(ts.buffer, key).experience, self.mesh)

    def _update(self, ts: TrainState, key):
        """One update from a uniform minibatch: critic (Eq. 7; TD3's twin form), actor (Eq. 8),
        targets (Eq. 9); with a policy delay the actor and targets move every policy_delay-th."""
        c = self.config
        if c.twin_critics:  # DDPG keeps its single key use, so its runs stay bitwise as before
            key, key_noise = jax.random.split(key)
        batch = self._sample(ts, key)
        if c.twin_critics:
            (c_loss, q), c_grads = jax.value_and_grad(td3_critic_loss, has_aux=True)(
                ts.critic_params, ts.target_critic_params, ts.target_actor_params, batch, key_noise,
                actor_apply=self.actor.apply, critic_apply=self.critic.apply, gamma=c.gamma,
                noise=c.target_noise, noise_clip=c.target_noise_clip)
            first_critic = lambda p, x, a: self.critic.apply(jax.tree.map(lambda t: t[0], p), x, a)  # noqa: E731
        else:
            (c_loss, q), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(
                ts.critic_params, ts.target_critic_params, ts.target_actor_params, batch,
                actor_apply=self.actor.apply, critic_apply=self.critic.apply, gamma=c.gamma)
            first_critic = self.critic.apply
        c_updates, critic_opt_state = self.critic_opt.update(c_grads, ts.critic_opt_state)
        critic_params = optax.apply_updates(ts.critic_params, c_updates)
        a_loss, a_grads = jax.value_and_grad(actor_loss)(
            ts.actor_params, critic_params, batch, actor_apply=self.actor.apply, critic_apply=first_critic)
        a_updates, actor_opt_state = self.actor_opt.update(a_grads, ts.actor_opt_state)
        actor_params = optax.apply_updates(ts.actor_params, a_updates)
        delayed = dict(actor_params=actor_params, actor_opt_state=actor_opt_state,
                       target_actor_params=soft_update(ts.target_actor_params, actor_params, c.tau),
                       target_critic_params=soft_update(ts.target_critic_params, critic_params, c.tau))
        if c.policy_delay > 1:
            move = ts.updates % c.policy_delay == 0
            delayed = jax.tree.map(lambda new, old: jnp.where(move, new, old), delayed,
                                   {k: getattr(ts, k) for k in delayed})
        ts = ts.replace(critic_params=critic_params, critic_opt_state=critic_opt_state, updates=ts.updates + 1, **delayed)
        return ts, dict(critic_loss=c_loss, actor_loss=a_loss, q=q)

    def _train_step(self, ts: TrainState, _):
        key, key_act, key_update = jax.random.split(ts.key, 3)
        env_state, belief, episode_return, transition, stats = self._act_and_step(ts, key_act)
        ts = ts.replace(
            env_state=env_state, belief=belief, episode_return=episode_return, key=key,
            buffer=self.buffer.add(ts.buffer, transition), env_steps=ts.env_steps + self.num_envs)

        def updates(ts):
            ts, losses = jax.lax.scan(self._update, ts, jax.random.split(key_update, self.config.updates_per_step))
            return ts, dict(jax.tree.map(jnp.mean, losses), updated=jnp.float32(1))

        def no_update(ts):
            return ts, dict(critic_loss=jnp.float32(0), actor_loss=jnp.float32(0), q=jnp.float32(0), updated=jnp.float32(0))

        ts, losses = jax.lax.cond(self.buffer.can_sample(ts.buffer) & (self.config.updates_per_step > 0),
                                  updates, no_update, ts)
        return ts, dict(stats, **losses)

    def epoch(self, ts: TrainState):
        """steps_per_epoch training steps. Returns the state and the epoch's summed/averaged stats."""
        ts, stats = jax.lax.scan(self._train_step, ts, None, length=self.steps_per_epoch)
        summed = {k: stats[k].sum() for k in ("episodes", "landed", "crashed", "return_sum")}
        n = jnp.maximum(stats["updated"].sum(), 1.0)  # average the losses over steps that updated
        averaged = {k: (stats["updated"] * stats[k]).sum() / n for k in ("critic_loss", "actor_loss", "q")}
        return ts, dict(summed, **averaged, reward=stats["reward"].mean())

    @staticmethod
    def keep_best(ts: TrainState, score) -> TrainState:
        """Remembers the current actor if `score` (e.g. mean landing success) beats the best so far.
        DDPG's policy can degrade late in a run; evaluation episodes pick the actor to keep."""
        better = score > ts.best_score
        best = jax.tree.map(lambda new, old: jnp.where(better, new, old), ts.actor_params, ts.best_actor_params)
        return ts.replace(best_actor_params=best, best_score=jnp.maximum(score, ts.best_score))

    # Using the learned policy.
    def controller(self, actor_params, env: UAVLanding | None = None) -> Controller:
        """The greedy hybrid controller (no exploration noise) for rollouts on `env`."""
        env = env if env is not None else self.env
        return hybrid_controller(env, self.policy, lambda x: self.actor.apply(actor_params, x))

    def task_grid(self, actor_params, key, env: UAVLanding, sigmas, episodes: int, modes=(LANDING, TRACKING)):
        """Greedy scores per (task in `modes`, trajectory of `env`, sigma), each over `episodes`
        fresh episodes, no intermittent window, all in one rollout: the landing success fraction
        of landing episodes, the tracking success rate (fraction of steps within track_dist) of
        tracking ones. Shape (modes, trajectories, sigmas)."""
        num_m, num_t, num_s = len(modes), len(env.trajectory_names), len(sigmas)
        mode, traj, sig = jnp.meshgrid(jnp.asarray(modes, jnp.int32), jnp.arange(num_t),
                                       jnp.asarray(sigmas, jnp.float32), indexing="ij")
        n = num_m * num_t * num_s * episodes
        episodes_batch = EpisodeParams(
            trajectory=jnp.repeat(traj.reshape(-1), episodes).astype(jnp.int32),
            noise_std=jnp.repeat(sig.reshape(-1), episodes),
            window_len=jnp.zeros(n, jnp.int32), window_start=jnp.ones(n, jnp.int32),
            mode=jnp.repeat(mode.reshape(-1), episodes))
        mesh = self.mesh if self.mesh is not None and n % self.mesh.size == 0 else None
        records = rollout(env, self.controller(actor_params, env), key, n, env.params.max_steps, episodes_batch, mesh=mesh)
        metrics = episode_metrics(records)
        score = jnp.where(episodes_batch.mode == TRACKING, metrics["tsr"] / 100.0, metrics["landed"])
        return score.reshape(num_m, num_t, num_s, episodes).mean(-1)

    def landing_grid(self, actor_params, key, env: UAVLanding, sigmas, episodes: int):
        """Landing success (fraction) per (trajectory of `env`, sigma). Shape (trajectories, sigmas)."""
        return self.task_grid(actor_params, key, env, sigmas, episodes, modes=(LANDING,))[0]
