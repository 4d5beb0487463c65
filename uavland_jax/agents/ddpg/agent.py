"""DDPG (§3.2) for the hybrid strategy, as an `Agent` of the off-policy loop: the actor flies
(vx, vy) with Eq. 6's decaying Gaussian exploration, Table 2 (or another vertical, hybrid.py)
flies vz; the critic learns Eq. 7, the actor Eq. 8, the targets follow Eq. 9. TD3 is the same
agent with twin critics, a policy delay and target smoothing."""

from __future__ import annotations

import dataclasses
from typing import Literal

import jax
import jax.numpy as jnp
import optax
from flax import struct

from uavland_jax.agents.critic_state import critic_input_size
from uavland_jax.agents.ddpg.losses import actor_loss, critic_loss, soft_update, td3_critic_loss
from uavland_jax.agents.ddpg.networks import Actor, Critic
from uavland_jax.agents.off_policy import Agent
from uavland_jax.agents.rewards import RewardSettings
from uavland_jax.checks import nonnegative, require
from uavland_jax.control.hybrid import (
    FILTERS,
    VERTICALS,
    HybridStrategy,
    check_command_smoothing,
    check_landing_smoothing,
)
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env.params import EnvParams

TERMINALS = ("none", "crash", "both")
REWARDS = ("env", "landing")  # what the critic learns from (agents/rewards.py)
GOLDEN = 0.6180339887  # spreads the guided envs evenly over any part of the batch (a trajectory group, a shard)
MAX_LR = 1.0  # Adam steps each weight by about the learning rate: beyond 1 a 30-unit network only diverges


@dataclasses.dataclass(frozen=True)
class DDPGConfig(RewardSettings):
    """Hyperparameters of DDPG (§3.2) and of what the actor and critic see."""

    hidden: int = 30
    """width of FC1 and FC3 (Table 1; Appendix C also uses 24 and 36)"""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor"""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic"""
    gamma: float = 0.95
    """discount per 0.05 s step"""
    tau: float = 0.005
    """soft target update (Eq. 9)"""
    explore_std_start: float = 0.3
    """Eq. 6: Gaussian action noise, in units of the [-1, 1] action, at the start of its decay"""
    explore_std_end: float = 0.05
    """... and at its end"""
    explore_decay_steps: int | None = None
    """env steps over which the noise decays linearly (None: the whole run)"""
    filter: Literal[FILTERS] = "kalman"
    """what the actor and rules read: kalman (the filter's estimate) or none (raw readings, the paper)"""
    asymmetric: bool = True
    """the critic also sees the true state (training only)"""
    vertical_priority: bool = True
    """horizontal commands leave Table 2's vz its share of the acceleration bound"""
    terminal: Literal[TERMINALS] = "crash"
    """episode ends that stop bootstrapping: none, crash or both (docs/modelling.md)"""
    vertical: Literal[VERTICALS] = "rules"
    """who flies vz: Table 2 (rules), a fixed descent when aligned (fixed), the actor, Table 2 for a downward
    camera (camera: descends while the platform is seen and centred, climbs to search, commits the last 1.6 m),
    or Table 2 holding where it climbs, on down over the pad at the landing height and waiting beside it (hold)"""
    centring_gain: float = 0.0
    """1/s: the horizontal command gains this times the estimated offset to the platform (a proportional loop under
    the actor; 0: off)"""
    centring_limit: float = 0.0
    """m/s: the centring term's speed is bounded by this (0: unbounded): a vehicle pulled faster than it can turn
    circles round a platform on a tight circle"""
    feedforward: bool = False
    """the horizontal command also gains the estimated platform velocity: with a centring gain, a tracker flies
    under the actor, which learns its residual"""
    action_penalty: float = 0.0
    """the actor's loss gains this times mean(a^2) in units of mean |Q|: keeps a residual actor near the tracker
    under it (--ddpg.feedforward, --ddpg.centring-gain) unless the critic sees a clear gain"""
    reward: Literal[REWARDS] = "env"
    """env (Eq. 3) or landing (Eq. 3 with descent shaping, landing bonus, crash penalty)"""
    twin_critics: bool = False
    """TD3: two critics, the target takes their minimum"""
    policy_delay: int = 1
    """TD3: actor and target updates every policy_delay critic updates"""
    target_noise: float = 0.0
    """TD3: std of the clipped noise on the target action (policy smoothing)"""
    target_noise_clip: float = 0.5
    """TD3: the clip of that noise"""
    command_history: int = 0
    """the actor also sees its last k horizontal commands: what a slow or delayed vehicle still acts on"""
    command_smoothing: float = 0.0
    """s: the horizontal command follows the actor's through a first-order low-pass of this time constant (0: off;
    needs command_history >= 1)"""
    landing_smoothing: float | None = None
    """s: that low-pass's time constant in a landing instead (None: command_smoothing's): gentler commands near the
    ground, where a slow vehicle asked to jump tilts, sinks and touches down beside the pad (needs command_history
    >= 1)"""
    smoothness: float = 0.0
    """the learning reward loses this times the squared step-to-step change of the horizontal command ((m/s)^2 a
    step; needs command_history >= 1: the critic sees the last command in the actor's input)"""
    guide: bool = False
    """the "actor" vertical's curriculum: a share of the exploring envs, falling linearly from all
    to none over the exploration's decay, fly Table 2's vz instead of the actor's"""

    def validate(self) -> None:
        require(self.filter in FILTERS, f"filter must be one of {FILTERS}, got {self.filter!r}")
        require(self.vertical in VERTICALS, f"vertical must be one of {VERTICALS}, got {self.vertical!r}")
        require(self.terminal in TERMINALS, f"terminal must be one of {TERMINALS}, got {self.terminal!r}")
        require(self.reward in REWARDS, f"reward must be one of {REWARDS}, got {self.reward!r}")
        self.validate_rewards()
        require(self.policy_delay >= 1, f"policy_delay must be positive, got {self.policy_delay}")
        require(nonnegative(self.target_noise) and nonnegative(self.target_noise_clip),
                "target noise must be >= 0 and finite")
        require(not self.guide or self.vertical == "actor", "guide is a curriculum for the actor's vz: it needs"
                " vertical 'actor'")
        for name in ("centring_gain", "centring_limit", "action_penalty"):
            require(nonnegative(getattr(self, name)), f"{name} must be >= 0 and finite, got {getattr(self, name)}")
        check_command_smoothing(self.command_smoothing, self.command_history)
        check_landing_smoothing(self.landing_smoothing, self.command_history)
        require(self.hidden >= 1, f"hidden must be positive, got {self.hidden}")
        require(nonnegative(self.smoothness) and (self.smoothness == 0 or self.command_history >= 1),
                f"smoothness must be >= 0 and finite and needs command_history >= 1 (the critic must see the last "
                "command), "
                f"got {self.smoothness} with {self.command_history}")
        require(0 < self.actor_lr <= MAX_LR and 0 < self.critic_lr <= MAX_LR,
                f"learning rates must be in (0, {MAX_LR:g}], got {self.actor_lr:g} and {self.critic_lr:g}")
        require(0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}")
        require(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
        require(nonnegative(self.explore_std_start) and nonnegative(self.explore_std_end),
                "exploration noise must be >= 0 and finite")
        require(self.explore_decay_steps is not None and self.explore_decay_steps >= 1,
                "explore_decay_steps must be positive (the registry sets it to the run's length)")


@struct.dataclass
class DDPGState:
    actor_params: dict
    critic_params: dict  # with twin critics, two stacked on a leading axis
    target_actor_params: dict
    target_critic_params: dict
    actor_opt_state: optax.OptState
    critic_opt_state: optax.OptState
    updates: jax.Array  # int32, critic updates done (the policy delay counts them)


def decaying(env_steps, start: float, end: float, decay_steps: int):
    """Linear decay from `start` to `end` over `decay_steps` env steps, then flat."""
    frac = jnp.minimum(env_steps / decay_steps, 1.0)
    return start + frac * (end - start)


def make_agent(config: DDPGConfig, env_params: EnvParams, kalman: KalmanConfig = KalmanConfig()) -> Agent:
    config.validate()
    c = config
    policy = HybridStrategy(env_params, filter=c.filter, kalman=kalman, vertical_priority=c.vertical_priority,
                          vertical=c.vertical, command_history=c.command_history,
                          command_smoothing=c.command_smoothing, landing_smoothing=c.landing_smoothing,
                          centring_gain=c.centring_gain, centring_limit=c.centring_limit, feedforward=c.feedforward)
    actor, critic = Actor(hidden=c.hidden, action_size=policy.action_size), Critic(hidden=c.hidden)
    actor_opt, critic_opt = optax.adam(c.actor_lr), optax.adam(c.critic_lr)
    critic_size = critic_input_size(policy, c.asymmetric)
    table2 = dataclasses.replace(policy, vertical="rules")  # the guide: Table 2 on the same perception

    def init(keys) -> DDPGState:
        key_actor, key_critic = keys
        actor_params = actor.init(key_actor, jnp.zeros(policy.actor_input_size))
        init_critic = lambda k: critic.init(k, jnp.zeros(critic_size), jnp.zeros(policy.action_size))  # noqa: E731
        if c.twin_critics:
            critic_params = jax.vmap(init_critic)(jax.random.split(key_critic))
        else:
            critic_params = init_critic(key_critic)
        return DDPGState(actor_params=actor_params, critic_params=critic_params, target_actor_params=actor_params,
                         target_critic_params=critic_params, actor_opt_state=actor_opt.init(actor_params),
                         critic_opt_state=critic_opt.init(critic_params), updates=jnp.zeros((), jnp.int32))

    def explore(state: DDPGState, actor_in, belief, task, env_steps, key):
        """Eq. 6's Gaussian noise on the actor's action; the buffer keeps the action the command flies.
        With a guide, a share of the envs fly Table 2's vz: landings the critic learns
        from before the actor's own descent finds them (an episode that never lands never shows
        what the landing bonus is worth)."""
        action = actor.apply(state.actor_params, actor_in)
        std = decaying(env_steps, c.explore_std_start, c.explore_std_end, c.explore_decay_steps)
        action = jnp.clip(action + std * jax.random.normal(key, action.shape), -1.0, 1.0)
        command = jax.vmap(policy.command)(action, belief, task)
        if c.guide:  # env i is guided while frac(i x golden ratio) < share: the share, spread over the batch
            share = decaying(env_steps, 1.0, 0.0, c.explore_decay_steps)
            guided = jnp.mod(jnp.arange(action.shape[0]) * GOLDEN, 1.0) < share
            command = jnp.where(guided[:, None], jax.vmap(table2.command)(action, belief, task), command)
        return command, jax.vmap(policy.executed_action)(command, belief, task)

    def reward(stepped, command, belief):
        # The time limit never stops bootstrapping; a crash ends all future reward; a landing may
        # count as continued tracking (the actor flies only the horizontal).
        crash, landing = stepped.metrics["crash"], stepped.metrics["success"]
        terminal = {"none": 0.0 * crash, "crash": crash, "both": crash + landing}[c.terminal]
        if c.reward == "env":
            r = stepped.reward
        else:
            r = c.landing_reward(stepped, env_params)
        if c.smoothness:  # what the vehicle is asked to jump
            r = r - c.smoothness * jnp.sum((command[:, :2] - belief.commands[:, 0]) ** 2, axis=-1)
        return c.reward_scale * r, 1.0 - terminal

    def update(state: DDPGState, batch, key):
        """Critic (Eq. 7; TD3's twin form), actor (Eq. 8), targets (Eq. 9); with a policy delay
        the actor and targets move every policy_delay-th update."""
        if c.twin_critics:
            (c_loss, q), c_grads = jax.value_and_grad(td3_critic_loss, has_aux=True)(
                state.critic_params, state.target_critic_params, state.target_actor_params, batch,
                jax.random.split(key)[1], actor_apply=actor.apply, critic_apply=critic.apply, gamma=c.gamma,
                noise=c.target_noise, noise_clip=c.target_noise_clip)
            first_critic = lambda p, x, a: critic.apply(jax.tree.map(lambda t: t[0], p), x, a)  # noqa: E731
        else:
            (c_loss, q), c_grads = jax.value_and_grad(critic_loss, has_aux=True)(
                state.critic_params, state.target_critic_params, state.target_actor_params, batch,
                actor_apply=actor.apply, critic_apply=critic.apply, gamma=c.gamma)
            first_critic = critic.apply
        c_updates, critic_opt_state = critic_opt.update(c_grads, state.critic_opt_state)
        critic_params = optax.apply_updates(state.critic_params, c_updates)
        a_loss, a_grads = jax.value_and_grad(actor_loss)(
            state.actor_params, critic_params, batch, actor_apply=actor.apply, critic_apply=first_critic,
            action_penalty=c.action_penalty)
        a_updates, actor_opt_state = actor_opt.update(a_grads, state.actor_opt_state)
        actor_params = optax.apply_updates(state.actor_params, a_updates)
        delayed = dict(actor_params=actor_params, actor_opt_state=actor_opt_state,
                       target_actor_params=soft_update(state.target_actor_params, actor_params, c.tau),
                       target_critic_params=soft_update(state.target_critic_params, critic_params, c.tau))
        if c.policy_delay > 1:
            move = state.updates % c.policy_delay == 0
            delayed = jax.tree.map(lambda new, old: jnp.where(move, new, old), delayed,
                                   {k: getattr(state, k) for k in delayed})
        state = state.replace(critic_params=critic_params, critic_opt_state=critic_opt_state,
                              updates=state.updates + 1, **delayed)
        return state, dict(critic_loss=c_loss, actor_loss=a_loss, q=q)

    return Agent(policy=policy, init=init, explore=explore, greedy=actor.apply,
                 policy_params=lambda state: state.actor_params, reward=reward, update=update,
                 loss_names=("critic_loss", "actor_loss", "q"), stored_action_size=policy.action_size,
                 critic_sees_state=c.asymmetric)
