"""What an asymmetric critic sees beside the actor's input, in training only: the true state from
the simulator. It lives with the learners, not in control/: no controller reads a simulator field."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavland_jax.control.hybrid import INPUT_SCALE, HybridStrategy
from uavland_jax.env.dynamics import GRAVITY
from uavland_jax.env.params import EnvParams
from uavland_jax.env.uav_landing import SimState
from uavland_jax.env.vehicles import thrust_axis

TRUE_STATE_SIZE = 8  # relative position and height, UAV velocity, platform velocity


def critic_input_size(policy: HybridStrategy, sees_state: bool) -> int:
    """The critic's input: the actor's, after the true state when it sees that."""
    p = policy.params
    state_size = TRUE_STATE_SIZE + (2 if p.windy else 0) + (2 if "attitude" in p.plant else 0) \
        + (2 if p.crazyflow else 0)
    return policy.actor_input_size + (state_size if sees_state else 0)


def critic_state_input(sim: SimState, params: EnvParams) -> jax.Array:
    """The true relative state; in a windy env also the air's horizontal velocity (steady wind
    plus gusts), which decides where the UAV drifts, and on the attitude plant its tilt as
    g tan(tilt) per axis (m/s^2: about the acceleration it gives), on a crazyflow drone g times its
    thrust axis's horizontal components (the same near hover)."""
    rel = sim.plat_pos[:2] - sim.uav_pos[:2]
    height = sim.uav_pos[2:3] - sim.plat_pos[2:3]
    state = [rel, height, sim.uav_vel, sim.plat_vel[:2]]
    if params.windy:
        state.append(sim.episode.wind + sim.gust)
    if "attitude" in params.plant:
        state.append(GRAVITY * jnp.tan(sim.tilt))
    if params.crazyflow:
        state.append(GRAVITY * thrust_axis(sim.body))
    return jnp.concatenate(state) / INPUT_SCALE
