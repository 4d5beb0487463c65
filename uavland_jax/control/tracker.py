"""The tracker alone: the loop a residual actor flies over (HybridStrategy's feedforward and centring
gain), with no actor. Its horizontal command is the platform's estimated velocity plus `gain` times the
estimated offset (that term's speed at most `limit`, 0: unbounded); Table 2, or another of
hybrid.VERTICALS, flies the vertical from the same estimate. A classical baseline for slow and delayed
vehicles, whose lag a learned actor on its own does not master (docs/vehicles.md)."""

from __future__ import annotations

import jax.numpy as jnp

from uavland_jax.control.base import Controller
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env.uav_landing import UAVLanding

# The filter of the residual runs: the noise read from the deck's channels, the vehicle's lag as a disturbance.
VEHICLE_KALMAN = KalmanConfig(noise_from="deck", disturbance_std=1.0)


def tracker_controller(env: UAVLanding, kalman: KalmanConfig = VEHICLE_KALMAN, gain: float = 1.0,
                       vertical: str = "rules", limit: float = 0.0) -> Controller:
    policy = HybridStrategy(env.params, kalman=kalman, centring_gain=gain, centring_limit=limit, feedforward=True,
                            vertical=vertical)
    return hybrid_controller(env, policy, lambda actor_input: jnp.zeros(policy.action_size, jnp.float32))
