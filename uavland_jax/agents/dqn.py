"""The DQN baselines of the paper's Fig. 10 (Polvara et al.): discrete velocity commands, double
DQN with a soft-updated target network and uniform replay, on the DDPG trainer's envs, Kalman
perception and loop (only acting and learning differ).

- "single": one DQN over a joint set of 7 x 7 horizontal velocities x 3 vertical commands (hold,
  descend at 1 m/s, land: descend at 3 m/s), 147 actions, learning from the "landing" reward.
- "multi": a hierarchy of two DQNs: one aligns over the platform (the 49 horizontal velocities,
  learning from Eq. 3's tracking reward, always in control of vx, vy), one descends (the 3
  vertical commands, learning from the landing reward), consulted while the estimate puts the
  UAV within land_dist of the platform; otherwise the altitude is held (climbing back when lost).

The originals moved 0.5 m/s at a time after a slow platform; ours must follow 3-5 m/s, so the
horizontal set spans 0, +-1 (fine corrections), +-3 and +-6 m/s per axis (catching a 5 m/s
platform); the UAV's velocity lag smooths the switching between them.
"""

from __future__ import annotations

import dataclasses

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from uavland_jax.agents.ddpg.losses import soft_update
from uavland_jax.agents.ddpg.train import DDPGConfig, Trainer, TrainState
from uavland_jax.control.base import Controller
from uavland_jax.control.hybrid import INPUT_SCALE, hybrid_controller, vz_to_actor
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env.landing_rules import climb_back_vz
from uavland_jax.env.uav_landing import UAVLanding

HORIZONTAL_SPEEDS = (-6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0)  # m/s, per axis
VERTICAL_SPEEDS = (0.0, -1.0, -3.0)  # m/s in our frame (negative descends): hold, descend, land
HIERARCHIES = {"dqn-single": "single", "dqn-multi": "multi"}  # train.py --algo -> hierarchy
HIDDEN = 64  # two hidden layers: 147 outputs want more than Table 1's 30 units


class QNetwork(nn.Module):
    num_actions: int

    @nn.compact
    def __call__(self, x):
        x = nn.relu(nn.Dense(HIDDEN)(x))
        x = nn.relu(nn.Dense(HIDDEN)(x))
        return nn.Dense(self.num_actions)(x)


class DQNTrainer(Trainer):
    """`Trainer` with discrete actions. Exploration is epsilon-greedy, epsilon decaying linearly
    from config.explore_std_start to explore_std_end. The Q-networks' parameters live in the
    state's actor fields (so keep_best and the checkpoints treat them as the policy)."""

    def __init__(self, env: UAVLanding, config: DDPGConfig, num_envs: int, steps_per_epoch: int,
                 kalman: KalmanConfig = KalmanConfig(), mesh=None, hierarchy: str = "single"):
        if hierarchy not in HIERARCHIES.values():
            raise ValueError(f"hierarchy must be one of {tuple(HIERARCHIES.values())}, got {hierarchy!r}")
        # The actions' vertical goes through the actor-vertical path; the inputs are the Kalman estimate's.
        config = dataclasses.replace(config, vertical="actor", filter="kalman", asymmetric=False)
        super().__init__(env, config, num_envs, steps_per_epoch, kalman, mesh)
        self.hierarchy = hierarchy
        p = env.params
        grid = np.array([(vx, vy) for vx in HORIZONTAL_SPEEDS for vy in HORIZONTAL_SPEEDS], np.float32) / p.uav_vxy_max
        self.horizontal = jnp.asarray(grid)
        self.vertical = vz_to_actor(jnp.asarray(VERTICAL_SPEEDS, jnp.float32), p)  # in the actor-vertical's units
        n_h, n_v = len(grid), len(VERTICAL_SPEEDS)
        sizes = {"single": {"q": n_h * n_v}, "multi": {"align": n_h, "descend": n_v}}
        self.nets = {name: QNetwork(n) for name, n in sizes[hierarchy].items()}
        self.stored_action_size = 2  # (joint index, 0) or (alignment index, descent index)
        self.reward_size = 2  # (Eq. 3, landing reward)

    # Networks and the state's shapes.
    def _init_actor(self, key):
        keys = jax.random.split(key, len(self.nets))
        return {name: net.init(k, jnp.zeros(self.policy.actor_input_size)) for (name, net), k in zip(self.nets.items(), keys)}

    def _init_critic(self, key):
        return {"unused": jnp.zeros(1)}  # DQN has no critic; the Q-networks are the actor's fields

    def _q(self, params, x):
        return {name: net.apply(params[name], x) for name, net in self.nets.items()}

    # Acting: everything from the actor input (the Kalman estimate, scaled by INPUT_SCALE).
    def _action(self, indices, x):
        """The 3-D action in the hybrid policy's units for (first, second) indices."""
        if self.hierarchy == "single":
            n_v = self.vertical.shape[0]
            h, v = self.horizontal[indices[0] // n_v], self.vertical[indices[0] % n_v]
            return jnp.concatenate([h, v[None]])
        p = self.env.params
        height, dist = x[2] * INPUT_SCALE, jnp.sqrt(jnp.sum(x[:2] ** 2)) * INPUT_SCALE
        fallback = vz_to_actor(jnp.where(dist > p.lost_dist, climb_back_vz(height, p), 0.0), p)  # as Table 2 when lost
        v = jnp.where(dist < p.land_dist, self.vertical[indices[1]], fallback)
        return jnp.concatenate([self.horizontal[indices[0]], v[None]])

    def _greedy(self, params, x):
        q = self._q(params, x)
        if self.hierarchy == "single":
            return jnp.stack([jnp.argmax(q["q"], -1), jnp.zeros(x.shape[:-1], jnp.int32)], -1)
        return jnp.stack([jnp.argmax(q["align"], -1), jnp.argmax(q["descend"], -1)], -1)

    def _explore(self, ts: TrainState, actor_in, belief, mode, key):
        key_coin, key_pick = jax.random.split(key)
        greedy = self._greedy(ts.actor_params, actor_in)
        sizes = jnp.array([net.num_actions for net in self.nets.values()] + [1] * (2 - len(self.nets)))
        random_pick = (jax.random.uniform(key_pick, greedy.shape) * sizes).astype(jnp.int32)
        explore = jax.random.uniform(key_coin, greedy.shape) < self.explore_std(ts.env_steps)
        indices = jnp.where(explore, jnp.minimum(random_pick, sizes - 1), greedy)
        action = jax.vmap(self._action)(indices, actor_in)
        return jax.vmap(self.policy.command)(action, belief, mode), indices.astype(jnp.float32)

    def _reward_and_discount(self, stepped):
        """(Eq. 3, landing reward) and their discounts (a crash ends both; a landing the second)."""
        crash, landing = stepped.metrics["crash"], stepped.metrics["success"]
        reward = jnp.stack([stepped.reward, self._landing_reward(stepped)], -1)
        return reward, jnp.stack([1.0 - crash, 1.0 - crash - landing], -1)

    # Learning.
    def _update(self, ts: TrainState, key):
        """One double-DQN update of every network: the online network picks the next action, the
        target network values it; each learns from its own reward, on the transitions it acted in
        (the descent DQN: those that began within land_dist)."""
        c = self.config
        batch = self._sample(ts, key)
        index = batch.action.astype(jnp.int32)
        every = jnp.ones(batch.reward.shape[0])
        if self.hierarchy == "single":  # (network, reward/discount column, action column, mask)
            plan = [("q", 1, 0, every)]
        else:
            aligned = jnp.sqrt(jnp.sum(batch.actor_obs[:, :2] ** 2, -1)) * INPUT_SCALE < self.env.params.land_dist
            plan = [("align", 0, 0, every), ("descend", 1, 1, aligned.astype(jnp.float32))]

        def loss_fn(params):
            q, next_online = self._q(params, batch.actor_obs), self._q(params, batch.next_actor_obs)
            next_target = self._q(ts.target_actor_params, batch.next_actor_obs)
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

        (loss, q_mean), grads = jax.value_and_grad(loss_fn, has_aux=True)(ts.actor_params)
        updates, opt_state = self.actor_opt.update(grads, ts.actor_opt_state)
        params = optax.apply_updates(ts.actor_params, updates)
        ts = ts.replace(actor_params=params, actor_opt_state=opt_state, updates=ts.updates + 1,
                        target_actor_params=soft_update(ts.target_actor_params, params, c.tau))
        return ts, dict(critic_loss=loss, actor_loss=jnp.float32(0), q=q_mean)

    # Using the learned policy.
    def controller(self, actor_params, env: UAVLanding | None = None) -> Controller:
        """The greedy policy for rollouts on `env` (action_dims=3), through the hybrid controller."""
        env = env if env is not None else self.env
        act = lambda x: self._action(self._greedy(actor_params, x), x)  # noqa: E731
        return hybrid_controller(env, self.policy, act)
