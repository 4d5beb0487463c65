"""What both agent families learn from: the env's reward (Eq. 3) or the "landing" reward, for a
vertical the agent flies (docs/modelling.md), times a scale. Their configs derive from
RewardSettings, so the settings and their flags are one definition."""

from __future__ import annotations

import dataclasses
from typing import Literal

import jax.numpy as jnp

from uavland_jax.checks import nonnegative, positive, require
from uavland_jax.env.params import EnvParams

# The landing reward: Eq. 3, a descent reward while aligned, a landing bonus and a crash penalty.
# "height": up to 10 a step for being low; "speed": 10 a step per m/s of descent; "glide": the
# same, for descent up to half the height per second (Table 2's slope).
DESCENT_SHAPINGS = ("height", "speed", "glide")
DESCENT_REWARD = 10.0


@dataclasses.dataclass(frozen=True)
class RewardSettings:
    """The landing reward's settings and the scale of the learning reward."""

    landing_bonus: float = 1000.0
    """the landing reward's bonus for touching down"""
    crash_penalty: float = 100.0
    """the landing reward's penalty for touching the ground off the platform"""
    descent_shaping: Literal[DESCENT_SHAPINGS] = "speed"
    """the landing reward's pay while aligned: for being low (height), for descending (speed), or for
    descending no faster than half the height per second (glide)"""
    reward_scale: float = 1.0
    """the learning reward is multiplied by this (the landing reward's 1000s make Q values that a small
    network grows slowly into, and a Huber loss is quadratic only within 1 of its target)"""

    def validate_rewards(self) -> None:
        require(nonnegative(self.landing_bonus) and nonnegative(self.crash_penalty),
                "landing_bonus and crash_penalty must be >= 0 and finite")
        require(self.descent_shaping in DESCENT_SHAPINGS,
                f"descent_shaping must be one of {DESCENT_SHAPINGS}, got {self.descent_shaping!r}")
        require(positive(self.reward_scale),
                f"reward_scale must be positive and finite, got {self.reward_scale}")

    def landing_reward(self, stepped, params: EnvParams):
        """Eq. 3 with descent shaping, the landing bonus and the crash penalty. Paid for being low,
        hovering low earns as much as landing; paid for descending, it does not."""
        m = stepped.metrics
        if self.descent_shaping == "height":
            pay = 1.0 - jnp.clip(m["height"] / params.start_altitude, 0.0, 1.0)
        else:
            pay = jnp.maximum(-stepped.pipeline_state.uav_vel[..., 2], 0.0)  # m/s of descent
            if self.descent_shaping == "glide":  # a faster final approach earns nothing more
                pay = jnp.minimum(pay, 0.5 * m["height"])
        return (stepped.reward + DESCENT_REWARD * (m["dist"] < params.land_dist) * pay
                + self.landing_bonus * m["success"] - self.crash_penalty * m["crash"])
