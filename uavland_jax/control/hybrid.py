"""The paper's hybrid strategy (§3.1): a learned actor gives the horizontal velocity, Table 2's
rules give the vertical. Both read only the sensors, through one of two perceptions:

- "kalman": the Kalman filter of `kalman.py` (noise-robust; the default),
- "none": the raw observation, memoryless, as in the paper (`--algo ddpg-faithful`).

The vertical can also come from elsewhere, for the paper's comparisons (`VERTICALS`):
- "rules": Table 2 (the paper's method),
- "fixed": a fixed-rate descent while the estimate is aligned over the platform, altitude held
  otherwise (DDPG two-dimensional, Rodriguez-Ramos et al.),
- "actor": the actor's third output (the paper's future work: vz in the action space).

The actor's input is made here too, so training and evaluation feed it the same numbers.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp

from uavland_jax.control.base import Controller
from uavland_jax.control.kalman import KalmanConfig, KalmanState, kalman_init, kalman_step
from uavland_jax.env.dynamics import lag_gain
from uavland_jax.env.landing_rules import climb_back_vz, landing_vz
from uavland_jax.env.params import TRACKING, EnvParams
from uavland_jax.env.uav_landing import UAVLanding, observed_height_dist

FILTERS = ("kalman", "none")
VERTICALS = ("rules", "fixed", "actor")
FIXED_DESCENT = 1.0  # m/s, the "fixed" vertical's descent while aligned (within land_dist)
INPUT_SCALE = 5.0  # m and m/s: typical relative distances and speeds, to keep network inputs near 1


@dataclasses.dataclass(frozen=True)
class HybridStrategy:
    """Everything of the hybrid strategy but the actor: how the actor and the landing rules perceive
    the readings, what the actor sees, and how its action becomes a velocity command."""

    params: EnvParams
    filter: str = "kalman"
    kalman: KalmanConfig = KalmanConfig()
    vertical_priority: bool = True  # keep the vertical command flyable within the accel bound
    vertical: str = "rules"

    def __post_init__(self):
        if self.filter not in FILTERS:
            raise ValueError(f"filter must be one of {FILTERS}, got {self.filter!r}")
        if self.vertical not in VERTICALS:
            raise ValueError(f"vertical must be one of {VERTICALS}, got {self.vertical!r}")

    @property
    def action_size(self) -> int:
        """The actor's outputs: (vx, vy), and vz with the "actor" vertical."""
        return 3 if self.vertical == "actor" else 2

    @property
    def actor_input_size(self) -> int:
        return 8 if self.filter == "kalman" else 12

    def perceive_first(self, obs) -> KalmanState:
        belief = kalman_init(obs, self.params, self.kalman)
        return belief.replace(mean=obs) if self.filter == "none" else belief

    def perceive(self, belief: KalmanState, command, obs) -> KalmanState:
        """The belief after `command` was flown and `obs` came back."""
        if self.filter == "none":
            return belief.replace(mean=obs, last_obs=obs)
        return kalman_step(belief, command, obs, self.params, self.kalman)

    def actor_input(self, belief: KalmanState) -> jax.Array:
        m = belief.mean
        if self.filter == "none":  # the paper's 12 observed values, scaled to about [-1, 1]
            half_x, half_y = self.params.half_arena
            scale = jnp.array([half_x, half_y, self.params.start_altitude] + [INPUT_SCALE] * 3
                              + [half_x, half_y, self.params.start_altitude] + [INPUT_SCALE] * 3, jnp.float32)
            return m / scale
        # The estimate alone: given the filter's uncertainty too, the actor learned to hang back
        # from a platform it could not see (docs/modelling.md).
        return jnp.concatenate([m[6:8] - m[0:2], m[2:3] - m[8:9], m[3:6], m[9:11]]) / INPUT_SCALE

    def command(self, action, belief: KalmanState, task) -> jax.Array:
        """Velocity command (m/s, our frame): actor's (vx, vy) in [-1, 1], vz from `vertical`,
        or 0 in a tracking episode (`task`: params.TASKS's index; altitude held)."""
        p = self.params
        action = jnp.clip(jnp.nan_to_num(action), -1.0, 1.0)
        height, dist = observed_height_dist(belief.mean)
        if self.vertical == "actor":
            vz = actor_to_vz(action[2], p)
        elif self.vertical == "fixed":  # climbs back when lost, as Table 2 does
            held = jnp.where(dist > p.lost_dist, climb_back_vz(height, p), 0.0)
            vz = jnp.where(dist < p.land_dist, -FIXED_DESCENT, held)
        else:
            vz = landing_vz(height, dist, p)
        vz = jnp.where(task == TRACKING, 0.0, vz)
        vxy = action[:2] * p.uav_vxy_max
        if self.kalman.disturbance_std is not None and self.filter == "kalman":
            vxy = vxy - belief.disturbance / lag_gain(p)  # cancels the estimated push (kalman.py)
        if self.vertical_priority:
            vxy = self._leave_room_for_vz(vxy, vz, belief.mean[3:6])
        return jnp.concatenate([vxy, vz[None]])

    def _leave_room_for_vz(self, vxy, vz, velocity):
        """Shortens the horizontal command so that the acceleration it asks for leaves the
        vertical command its share of the UAV's acceleration bound (the bound is on the norm, so
        a hard horizontal manoeuvre would otherwise stop the UAV from braking its descent)."""
        p = self.params
        gain = lag_gain(p)
        accel_z = gain * (vz - velocity[2])
        room = jnp.sqrt(jnp.maximum(p.accel_max**2 - accel_z**2, 0.0))
        accel_xy = gain * (vxy - velocity[:2])
        norm = jnp.sqrt(jnp.sum(accel_xy**2))
        accel_xy = accel_xy * jnp.minimum(1.0, room / jnp.maximum(norm, 1e-9))
        return velocity[:2] + accel_xy / gain

    def executed_action(self, command) -> jax.Array:
        """The actor's action in [-1, 1] that `command` flies (what the replay buffer stores)."""
        p = self.params
        action = command[:2] / p.uav_vxy_max
        if self.vertical == "actor":
            action = jnp.concatenate([action, vz_to_actor(command[2], p)[None]])
        return jnp.clip(action, -1.0, 1.0)


def actor_to_vz(a, params: EnvParams):
    """The "actor" vertical's map of a in [-1, 1] onto the vz limits (m/s), piecewise linear so
    that the untrained actor's 0 hovers."""
    low, high = params.vz_up_limits
    return a * jnp.where(a > 0, high, -low)


def vz_to_actor(vz, params: EnvParams):
    """The inverse of `actor_to_vz`."""
    low, high = params.vz_up_limits
    return vz / jnp.where(vz > 0, high, -low)


def hybrid_controller(env: UAVLanding, policy: HybridStrategy, actor: Callable) -> Controller:
    """A Controller for rollouts: `actor(actor_input) -> action in [-1, 1]^action_size`. The env must take
    3-D actions (action_dims=3), since the vertical comes from the rules here."""
    if env.params.action_dims != 3:
        raise ValueError("the hybrid controller needs an env with action_dims=3")

    def init(obs, episode):
        return policy.perceive_first(obs), jnp.zeros(3, jnp.float32), episode.task, jnp.bool_(False)

    def act(carry, obs):
        belief, last_command, task, started = carry
        updated = policy.perceive(belief, last_command, obs)
        belief = jax.tree.map(lambda a, b: jnp.where(started, a, b), updated, belief)
        command = policy.command(actor(policy.actor_input(belief)), belief, task)
        return (belief, command, task, jnp.bool_(True)), env.velocity_to_action(command)

    return Controller(init, act)
