"""The paper's hybrid strategy (§3.1): a learned actor gives the horizontal velocity, Table 2's
rules give the vertical. Both read only the sensors, through one of two perceptions:

- "kalman": the Kalman filter of `kalman.py` (noise-robust; the default),
- "none": the raw observation, memoryless, as in the paper (`--algo ddpg-faithful`).

The vertical can also come from elsewhere, for the paper's comparisons (`VERTICALS`):
- "rules": Table 2 (the paper's method),
- "fixed": a fixed-rate descent while the estimate is aligned over the platform, altitude held
  otherwise (DDPG two-dimensional, Rodriguez-Ramos et al.),
- "actor": the actor's third output (the paper's future work: vz in the action space),
- "camera": Table 2 for a downward camera whose view narrows as the UAV descends
  (`landing_rules.camera_vz`): it descends only while the platform is seen and centred, searches
  by climbing when it is lost, and flies the last metre on the estimate;
- "hold": Table 2 for sensors that read alike at any height (`landing_rules.holding_vz`): the
  altitude held where Table 2 climbs, the descent over the pad to the ground, none beside it.

The actor's input is made here too, so training and evaluation feed it the same numbers.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from uavland_jax.checks import nonnegative, positive, require
from uavland_jax.control.base import Controller
from uavland_jax.control.kalman import KalmanConfig, KalmanState, kalman_init, kalman_step, push_estimate
from uavland_jax.env.dynamics import lag_gain, norm_bounded
from uavland_jax.env.landing_rules import COMMIT_GAIN, camera_commit, camera_vz, climb_back_vz, holding_vz, landing_vz
from uavland_jax.env.params import LANDING, TRACKING, EnvParams
from uavland_jax.env.sensors import OBS_SIZE
from uavland_jax.env.uav_landing import UAVLanding, observed_height_dist

FILTERS = ("kalman", "none")
VERTICALS = ("rules", "fixed", "actor", "camera", "hold")
FIXED_DESCENT = 1.0  # m/s, the "fixed" vertical's descent while aligned (within land_dist)
# The camera's strategy for an actor trained without one (docs/sensing.md): Table 2's camera form and a centring
# gain of 4/s under the actor (measured over 0, 2, 4, 6 and 8: an actor trained on Eq. 3 trails the platform by
# up to land_dist, which the camera's view does not forgive), with camera_strategy's filter; a landing's commands as
# quick as tracking's (a gentler landing loses a view that narrows near the ground: docs/sensing.md).
CAMERA_STRATEGY = dict(vertical="camera", centring_gain=4.0, landing_smoothing=None)
INPUT_SCALE = 5.0  # m and m/s: typical relative distances and speeds, to keep network inputs near 1


@struct.dataclass
class Recalling:
    """The belief of a strategy whose actor sees its own recent commands: the filter's, and those."""

    filter: KalmanState
    commands: jax.Array  # (command_history, 2) m/s, the last horizontal commands sent, newest first


@struct.dataclass
class Sighting:
    """The belief of a strategy with the "camera" vertical: the rest of its belief, and how long ago
    the platform was last seen (its readings changed; held, they repeat bit for bit)."""

    belief: KalmanState | Recalling
    unseen: jax.Array  # int32, steps since the platform's readings last changed (0: this step)


def check_command_smoothing(command_smoothing: float, command_history: int) -> None:
    """ValueError (one line) unless a low-pass of `command_smoothing` s (0: off) can fly with an actor that sees its
    last `command_history` commands (HybridStrategy's and DDPGConfig's check)."""
    require(nonnegative(command_smoothing) and (command_smoothing == 0 or command_history >= 1),
            "command_smoothing must be >= 0 and finite and needs command_history >= 1 (the actor must see the command "
            f"it smooths), got {command_smoothing} with {command_history}")


def check_landing_smoothing(landing_smoothing: float | None, command_history: int) -> None:
    """ValueError (one line) unless a landing's low-pass of `landing_smoothing` s (None: none of its own) can fly
    with an actor that sees its last `command_history` commands (HybridStrategy's and DDPGConfig's check)."""
    require(landing_smoothing is None or (positive(landing_smoothing) and command_history >= 1),
            "landing_smoothing must be positive and finite (or None) and needs command_history >= 1, "
            f"got {landing_smoothing} with {command_history}")


@dataclasses.dataclass(frozen=True)
class HybridStrategy:
    """Everything of the hybrid strategy but the actor: how the actor and the landing rules perceive
    the readings, what the actor sees, and how its action becomes a velocity command."""

    params: EnvParams
    filter: str = "kalman"
    kalman: KalmanConfig = KalmanConfig()
    vertical_priority: bool = True  # keep the vertical command flyable within the accel bound
    vertical: str = "rules"
    # The actor also sees its last k horizontal commands: what a slow or delayed vehicle still acts on.
    command_history: int = 0
    # s: the horizontal command follows the actor's through a first-order low-pass of this time
    # constant (0: off), so that a vehicle is not asked to jump; it needs command_history >= 1.
    command_smoothing: float = 0.0
    # s: the low-pass's time constant in a landing instead (None: command_smoothing's). Near the ground a slow
    # vehicle asked to jump tilts past what its thrust holds, sinks and touches down beside the pad (a flight
    # stack's land mode is gentler than its cruise too); at altitude a tracker needs the quicker command.
    landing_smoothing: float | None = None
    # 1/s: the horizontal command gains this times the estimated offset to the platform, a proportional
    # loop under the actor (0: off). An actor trained on Eq. 3, paid alike anywhere within land_dist,
    # trails the platform by up to that, which a camera's view, narrowing near the ground, does not forgive.
    centring_gain: float = 0.0
    # m/s: the centring term's speed bounded by this (0: unbounded). A vehicle pulled faster than it can turn
    # (its turn radius speed^2 / acceleration bound) circles round a platform on a circle tighter than that.
    centring_limit: float = 0.0
    # The horizontal command also gains the estimated platform velocity: with centring_gain, a feedforward-
    # plus-proportional tracker flies under the actor, which learns its residual (a slow vehicle's lag).
    feedforward: bool = False

    def __post_init__(self):
        if self.command_history < 0:
            raise ValueError(f"command_history must be >= 0, got {self.command_history}")
        check_command_smoothing(self.command_smoothing, self.command_history)
        check_landing_smoothing(self.landing_smoothing, self.command_history)
        if self.filter not in FILTERS:
            raise ValueError(f"filter must be one of {FILTERS}, got {self.filter!r}")
        if self.vertical not in VERTICALS:
            raise ValueError(f"vertical must be one of {VERTICALS}, got {self.vertical!r}")
        for name in ("centring_gain", "centring_limit"):
            if not nonnegative(getattr(self, name)):
                raise ValueError(f"{name} must be >= 0 and finite, got {getattr(self, name)}")

    @property
    def action_size(self) -> int:
        """The actor's outputs: (vx, vy), and vz with the "actor" vertical."""
        return 3 if self.vertical == "actor" else 2

    @property
    def actor_input_size(self) -> int:
        return (8 if self.filter == "kalman" else 12) + 2 * self.command_history

    def perceive_first(self, obs):
        """The belief from the first reading: a KalmanState, or a Recalling with command_history, inside
        a Sighting with the "camera" vertical."""
        belief = kalman_init(obs, self.params, self.kalman)
        belief = belief.replace(mean=obs[:OBS_SIZE]) if self.filter == "none" else belief
        if self.command_history:
            belief = Recalling(belief, jnp.zeros((self.command_history, 2), jnp.float32))
        return Sighting(belief, jnp.int32(0)) if self.vertical == "camera" else belief

    def perceive(self, belief, command, obs):
        """The belief after `command` was flown and `obs` came back."""
        recalled, estimate = self._recalled(belief), self.estimate(belief)
        seen = jnp.any(obs[6:OBS_SIZE] != estimate.last_obs[6:])
        if self.filter == "none":
            estimate = estimate.replace(mean=obs[:OBS_SIZE], last_obs=obs[:OBS_SIZE])
        else:
            estimate = kalman_step(estimate, command, obs, self.params, self.kalman)
        if self.command_history:
            estimate = Recalling(estimate, jnp.concatenate([command[None, :2], recalled.commands[:-1]]))
        return Sighting(estimate, jnp.where(seen, 0, belief.unseen + 1)) if self.vertical == "camera" else estimate

    def estimate(self, belief) -> KalmanState:
        """The filter's part of a belief."""
        belief = self._recalled(belief)
        return belief.filter if self.command_history else belief

    def _recalled(self, belief):
        """A belief without its Sighting: with command_history, the Recalling that holds the recent commands."""
        return belief.belief if self.vertical == "camera" else belief

    def actor_input(self, belief) -> jax.Array:
        m = self.estimate(belief).mean
        if self.filter == "none":  # the paper's 12 observed values, scaled to about [-1, 1]
            half_x, half_y = self.params.half_arena
            scale = jnp.array([half_x, half_y, self.params.start_altitude] + [INPUT_SCALE] * 3
                              + [half_x, half_y, self.params.start_altitude] + [INPUT_SCALE] * 3, jnp.float32)
            seen = m / scale
        else:  # The estimate alone: given the filter's uncertainty too, the actor learned to hang back
            # from a platform it could not see (docs/modelling.md).
            seen = jnp.concatenate([m[6:8] - m[0:2], m[2:3] - m[8:9], m[3:6], m[9:11]]) / INPUT_SCALE
        if self.command_history:
            return jnp.concatenate([seen, self._recalled(belief).commands.reshape(-1) / INPUT_SCALE])
        return seen

    @property
    def smoothing_gain(self) -> float:
        """The share of the step from the last horizontal command to the actor's that one step takes."""
        return self._gain(self.command_smoothing)

    @property
    def landing_smoothing_gain(self) -> float:
        """smoothing_gain in a landing."""
        return self.smoothing_gain if self.landing_smoothing is None else self._gain(self.landing_smoothing)

    @property
    def smooths(self) -> bool:
        """Whether the horizontal command is low-passed, in either task."""
        return self.command_smoothing > 0 or self.landing_smoothing is not None

    def _gain(self, time_constant: float) -> float:
        return 1.0 if time_constant == 0 else float(1.0 - np.exp(-self.params.dt / time_constant))

    def _smoothing_gain_of(self, task):
        """The low-pass's gain in the task `task` (params.TASKS's index)."""
        if self.landing_smoothing is None:
            return self.smoothing_gain
        return jnp.where(task == LANDING, jnp.float32(self.landing_smoothing_gain), jnp.float32(self.smoothing_gain))

    def command(self, action, belief, task) -> jax.Array:
        """Velocity command (m/s, our frame): actor's (vx, vy) in [-1, 1], vz from `vertical`,
        or 0 in a tracking episode (`task`: params.TASKS's index; altitude held)."""
        p = self.params
        last = self._recalled(belief).commands[0] if self.smooths else None
        unseen = belief.unseen if self.vertical == "camera" else None
        belief = self.estimate(belief)
        action = jnp.clip(jnp.nan_to_num(action), -1.0, 1.0)
        height, dist = observed_height_dist(belief.mean)
        if self.vertical == "camera":
            vz = camera_vz(height, dist, unseen, p)
        elif self.vertical == "actor":
            vz = actor_to_vz(action[2], p)
        elif self.vertical == "hold":
            vz = holding_vz(height, dist, p)
        elif self.vertical == "fixed":  # climbs back when lost, as Table 2 does
            held = jnp.where(dist > p.lost_dist, climb_back_vz(height, p), 0.0)
            vz = jnp.where(dist < p.land_dist, -FIXED_DESCENT, held)
        else:
            vz = landing_vz(height, dist, p)
        vz = jnp.where(task == TRACKING, 0.0, vz)
        vxy = action[:2] * p.uav_vxy_max + self.tracker(belief.mean)
        if self.vertical == "camera":  # the committed descent flies the estimate (landing_rules.camera_commit)
            on_estimate = belief.mean[9:11] + COMMIT_GAIN * (belief.mean[6:8] - belief.mean[0:2])
            vxy = jnp.where(camera_commit(height, dist, unseen, p) & (task != TRACKING), on_estimate, vxy)
        if self.kalman.disturbance_std is not None and self.filter == "kalman":
            vxy = vxy - push_estimate(belief) / lag_gain(p)  # cancels the estimated push (kalman.py)
        if last is not None:
            vxy = last + self._smoothing_gain_of(task) * (vxy - last)
        if self.vertical_priority:
            vxy = self._leave_room_for_vz(vxy, vz, belief.mean[3:6])
        return jnp.concatenate([vxy, vz[None]])

    def tracker(self, mean) -> jax.Array:
        """The horizontal command (m/s) flown under the actor's, from the estimate's mean: centring_gain
        times the offset to the platform (its speed at most centring_limit), plus its velocity with feedforward."""
        vxy = self.centring_gain * (mean[6:8] - mean[0:2])
        if self.centring_limit:
            vxy = norm_bounded(vxy, self.centring_limit)
        return vxy + mean[9:11] if self.feedforward else vxy

    def _leave_room_for_vz(self, vxy, vz, velocity):
        """Shortens the horizontal command so that the acceleration it asks for leaves the
        vertical command its share of the UAV's acceleration bound (the bound is on the norm, so
        a hard horizontal manoeuvre would otherwise stop the UAV from braking its descent)."""
        p = self.params
        gain = lag_gain(p)
        accel_z = gain * (vz - velocity[2])
        room = jnp.sqrt(jnp.maximum(p.accel_max**2 - accel_z**2, 0.0))
        accel_xy = norm_bounded(gain * (vxy - velocity[:2]), room)
        return velocity[:2] + accel_xy / gain

    def executed_action(self, command, belief, task) -> jax.Array:
        """The actor's action in [-1, 1] that `command` flies from `belief` in the task `task` (what the
        replay buffer stores; with smoothing, the action whose smoothed step is `command`; with a centring
        gain, less its term)."""
        p = self.params
        vxy = command[:2]
        if self.smooths:
            last = self._recalled(belief).commands[0]
            vxy = last + (vxy - last) / self._smoothing_gain_of(task)
        if self.centring_gain or self.feedforward:
            vxy = vxy - self.tracker(self.estimate(belief).mean)
        action = vxy / p.uav_vxy_max
        if self.vertical == "actor":
            action = jnp.concatenate([action, vz_to_actor(command[2], p)[None]])
        return jnp.clip(action, -1.0, 1.0)


def camera_strategy(kalman: KalmanConfig) -> KalmanConfig:
    """The filter `kalman` reading the platform relative to the UAV, as a downward camera sees it."""
    return dataclasses.replace(kalman, relative=True)


def actor_to_vz(a, params: EnvParams):
    """The "actor" vertical's map of a in [-1, 1] onto the vz limits (m/s), piecewise linear so
    that the untrained actor's 0 hovers."""
    low, high = params.vz_up_limits
    return a * jnp.where(a > 0, high, -low)


def vz_to_actor(vz, params: EnvParams):
    """The inverse of `actor_to_vz`."""
    low, high = params.vz_up_limits
    return vz / jnp.where(vz > 0, high, -low)


def belief_of(carry):
    """The policy's belief in a hybrid_controller's carry (HybridStrategy.estimate reads its filter)."""
    return carry[0]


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
