"""The DQN baselines of the paper's Fig. 10 (Polvara et al.): discrete velocity commands, double
DQN with a soft-updated target network and uniform replay, as an `Agent` of the off-policy loop
(the same envs, Kalman perception and replay as DDPG; only acting and learning differ).

- "single": one DQN over a joint set of 7 x 7 horizontal velocities x 3 vertical commands (hold,
  descend at 1 m/s, land: descend at 3 m/s), 147 actions, learning from the "landing" reward.
- "multi": a hierarchy of two DQNs: one aligns over the platform (the 49 horizontal velocities,
  learning from Eq. 3's tracking reward, always in control of vx, vy), one descends (the 3
  vertical commands, learning from the landing reward), consulted while the estimate puts the
  UAV within land_dist of the platform; otherwise the altitude is held (climbing back when lost).

The originals moved 0.5 m/s at a time after a slow platform; ours must follow 3-5 m/s. The
horizontal velocities are offsets (0, +-0.3, +-1, +-3 m/s an axis) from the platform velocity the
filter estimates, so the DQN corrects the position around a feedforward, as the PID does; with
absolute velocities (`relative=False`; 0, +-1, +-3, +-6 m/s before tuning) it dithered about 1 m
from a 3 m/s platform, outside the 0.8 m that landing needs (docs/tuning.md).
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from uavland_jax.agents.ddpg.agent import MAX_LR, decaying
from uavland_jax.agents.ddpg.losses import soft_update
from uavland_jax.agents.off_policy import Agent
from uavland_jax.agents.rewards import RewardSettings
from uavland_jax.checks import require
from uavland_jax.control.hybrid import INPUT_SCALE, HybridStrategy, vz_to_actor
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env.landing_rules import climb_back_vz
from uavland_jax.env.params import EnvParams

HORIZONTAL_SPEEDS = (-3.0, -1.0, -0.3, 0.0, 0.3, 1.0, 3.0)  # m/s per axis, offsets from the platform's velocity
VERTICAL_SPEEDS = (0.0, -1.0, -3.0)  # m/s in our frame (negative descends): hold, descend, land
HIERARCHIES = ("single", "multi")


@dataclasses.dataclass(frozen=True)
class DQNConfig(RewardSettings):
    """Hyperparameters of the DQN baselines."""

    hierarchy: Literal[HIERARCHIES] = "single"
    """single: one joint network; multi: an align/descend pair"""
    hidden: int = 64
    """width of the two hidden layers (147 outputs want more than Table 1's 30 units)"""
    speeds: tuple[float, ...] = HORIZONTAL_SPEEDS
    """the horizontal velocities (m/s) of each axis; the actions are their pairs"""
    relative: bool = True
    """the speeds are offsets from the platform velocity the filter estimates (a feedforward, as the PID's)"""
    lr: float = 3e-4
    """Adam learning rate of the Q-networks"""
    gamma: float = 0.95
    """discount per 0.05 s step"""
    tau: float = 0.001
    """soft target update"""
    epsilon_start: float = 1.0
    """epsilon-greedy exploration at the start of its linear decay"""
    epsilon_end: float = 0.05
    """... and at its end"""
    epsilon_decay_steps: int | None = 1_000_000
    """env steps over which epsilon decays (None: the whole run)"""

    def validate(self) -> None:
        require(self.hierarchy in HIERARCHIES, f"hierarchy must be one of {HIERARCHIES}, got {self.hierarchy!r}")
        require(self.hidden >= 1, f"hidden must be positive, got {self.hidden}")
        require(len(self.speeds) >= 2 and len(set(self.speeds)) == len(self.speeds),
                f"speeds must hold two or more distinct velocities, got {self.speeds}")
        require(0 < self.lr <= MAX_LR, f"the learning rate must be in (0, {MAX_LR:g}], got {self.lr:g}")
        require(0 <= self.gamma < 1, f"gamma must be in [0, 1), got {self.gamma}")
        require(0 < self.tau <= 1, f"tau must be in (0, 1], got {self.tau}")
        require(0 <= self.epsilon_end <= 1 and 0 <= self.epsilon_start <= 1, "epsilon must be in [0, 1]")
        self.validate_rewards()
        require(self.epsilon_decay_steps is not None and self.epsilon_decay_steps >= 1,
                "epsilon_decay_steps must be positive (the registry sets it to the run's length)")


class QNetwork(nn.Module):
    num_actions: int
    hidden: int = 64

    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(self.hidden)(x))
        x = nn.relu(nn.Dense(self.hidden)(x))
        return nn.Dense(self.num_actions)(x)


@struct.dataclass
class DQNState:
    q_params: dict  # {network name: params}
    target_q_params: dict
    opt_state: optax.OptState


class ActionSet:
    """The discrete actions and how an index pair becomes the hybrid policy's 3-D action."""

    def __init__(self, hierarchy: str, params: EnvParams, speeds=HORIZONTAL_SPEEDS, relative: bool = True):
        require(max(map(abs, speeds)) <= params.uav_vxy_max,
                f"speeds must be within the UAV's +-{params.uav_vxy_max:g} m/s, got {speeds}")
        self.hierarchy, self.params, self.relative = hierarchy, params, relative
        grid = np.array([(vx, vy) for vx in speeds for vy in speeds], np.float32)
        grid = grid / params.uav_vxy_max
        self.horizontal = jnp.asarray(grid)
        self.vertical = vz_to_actor(jnp.asarray(VERTICAL_SPEEDS, jnp.float32), params)  # in the actor-vertical's units
        n_h, n_v = len(grid), len(VERTICAL_SPEEDS)
        self.sizes = {"single": {"q": n_h * n_v}, "multi": {"align": n_h, "descend": n_v}}[hierarchy]

    def action(self, indices, x):
        """The 3-D action for (first, second) indices, from the actor input x (the estimate, scaled
        by INPUT_SCALE; x[6:8] is the platform's estimated velocity)."""
        p = self.params
        offset = x[6:8] * INPUT_SCALE / p.uav_vxy_max if self.relative else 0.0
        if self.hierarchy == "single":
            n_v = self.vertical.shape[0]
            h, v = self.horizontal[indices[0] // n_v], self.vertical[indices[0] % n_v]
            return jnp.concatenate([h + offset, v[None]])
        height, dist = x[2] * INPUT_SCALE, jnp.sqrt(jnp.sum(x[:2] ** 2)) * INPUT_SCALE
        fallback = vz_to_actor(jnp.where(dist > p.lost_dist, climb_back_vz(height, p), 0.0), p)  # as Table 2 when lost
        v = jnp.where(dist < p.land_dist, self.vertical[indices[1]], fallback)
        return jnp.concatenate([self.horizontal[indices[0]] + offset, v[None]])


def make_agent(config: DQNConfig, env_params: EnvParams, kalman: KalmanConfig = KalmanConfig()) -> Agent:
    """Exploration is epsilon-greedy; the buffer keeps the index pair (joint index, 0) or
    (alignment index, descent index) and two rewards (Eq. 3, the landing reward)."""
    config.validate()
    c = config
    # The actions' vertical goes through the actor-vertical path; the inputs are the Kalman estimate's.
    policy = HybridStrategy(env_params, filter="kalman", kalman=kalman, vertical="actor")
    actions = ActionSet(c.hierarchy, env_params, c.speeds, c.relative)
    nets = {name: QNetwork(n, c.hidden) for name, n in actions.sizes.items()}
    opt = optax.adam(c.lr)

    def q_values(params, x):
        return {name: net.apply(params[name], x) for name, net in nets.items()}

    def greedy_indices(params, x):
        q = q_values(params, x)
        if c.hierarchy == "single":
            return jnp.stack([jnp.argmax(q["q"], -1), jnp.zeros(x.shape[:-1], jnp.int32)], -1)
        return jnp.stack([jnp.argmax(q["align"], -1), jnp.argmax(q["descend"], -1)], -1)

    def init(keys) -> DQNState:
        keys = jax.random.split(keys[0], len(nets))
        params = {name: net.init(k, jnp.zeros(policy.actor_input_size)) for (name, net), k in zip(nets.items(), keys)}
        return DQNState(q_params=params, target_q_params=params, opt_state=opt.init(params))

    def explore(state: DQNState, actor_in, belief, task, env_steps, key):
        key_coin, key_pick = jax.random.split(key)
        greedy = greedy_indices(state.q_params, actor_in)
        sizes = jnp.array(list(actions.sizes.values()) + [1] * (2 - len(nets)))
        random_pick = (jax.random.uniform(key_pick, greedy.shape) * sizes).astype(jnp.int32)
        epsilon = decaying(env_steps, c.epsilon_start, c.epsilon_end, c.epsilon_decay_steps)
        explore = jax.random.uniform(key_coin, greedy.shape) < epsilon
        indices = jnp.where(explore, jnp.minimum(random_pick, sizes - 1), greedy)
        action = jax.vmap(actions.action)(indices, actor_in)
        return jax.vmap(policy.command)(action, belief, task), indices.astype(jnp.float32)

    def reward(stepped, command, belief):
        """(Eq. 3, landing reward) and their discounts (a crash ends both; a landing the second)."""
        crash, landing = stepped.metrics["crash"], stepped.metrics["success"]
        shaped = c.landing_reward(stepped, env_params)
        rewards = c.reward_scale * jnp.stack([stepped.reward, shaped], -1)
        return rewards, jnp.stack([1.0 - crash, 1.0 - crash - landing], -1)

    def update(state: DQNState, batch, key):
        """One double-DQN update of every network: the online network picks the next action, the
        target network values it; each learns from its own reward, on the transitions it acted in
        (the descent DQN: those that began within land_dist)."""
        index = batch.action.astype(jnp.int32)
        every = jnp.ones(batch.reward.shape[0])
        if c.hierarchy == "single":  # (network, reward/discount column, action column, mask)
            plan = [("q", 1, 0, every)]
        else:
            aligned = jnp.sqrt(jnp.sum(batch.actor_obs[:, :2] ** 2, -1)) * INPUT_SCALE < env_params.land_dist
            plan = [("align", 0, 0, every), ("descend", 1, 1, aligned.astype(jnp.float32))]

        def loss_fn(params):
            q, next_online = q_values(params, batch.actor_obs), q_values(params, batch.next_actor_obs)
            next_target = q_values(state.target_q_params, batch.next_actor_obs)
            total, q_mean = 0.0, 0.0
            for name, column, a, mask in plan:
                best_next = jnp.argmax(next_online[name], -1)[:, None]
                next_value = jnp.take_along_axis(next_target[name], best_next, -1)[:, 0]
                target = batch.reward[:, column] + c.gamma * batch.discount[:, column] * next_value
                chosen = jnp.take_along_axis(q[name], index[:, a:a + 1], -1)[:, 0]
                error = optax.huber_loss(chosen, jax.lax.stop_gradient(target))
                total = total + jnp.sum(mask * error) / jnp.maximum(mask.sum(), 1.0)
                q_mean = q_mean + chosen.mean() / len(plan)
            return total, q_mean

        (loss, q_mean), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.q_params)
        updates, opt_state = opt.update(grads, state.opt_state)
        params = optax.apply_updates(state.q_params, updates)
        return DQNState(q_params=params, target_q_params=soft_update(state.target_q_params, params, c.tau),
                        opt_state=opt_state), dict(q_loss=loss, q=q_mean)

    return Agent(policy=policy, init=init, explore=explore,
                 greedy=lambda params, x: actions.action(greedy_indices(params, x), x),
                 policy_params=lambda state: state.q_params, reward=reward, update=update,
                 loss_names=("q_loss", "q"), stored_action_size=2, reward_size=2)
