"""The controller interface used by rollouts and evaluation.

A controller is two pure functions over one env (vmapped by the caller):
    init(obs, episode) -> carry
    act(carry, obs) -> (carry, action)   # action in [-1, 1], the env's action_size
It sees only the observation and the per-episode protocol (for example which trajectory's
gains to use), never the true state.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax.numpy as jnp

from uavland_jax.control.pid import gains_table, pid_init, pid_velocity
from uavland_jax.env.landing_rules import landing_vz
from uavland_jax.env.uav_landing import UAVLanding, observed_height_dist


class Controller(NamedTuple):
    init: Callable
    act: Callable


def pid_controller(env: UAVLanding, derivative_tau: float = 2.0, feedforward: bool = True) -> Controller:
    """Appendix A's PID with Table A1 gains for the episode's trajectory; Table 2 gives the
    vertical speed (inside the env with action_dims=2, here with action_dims=3)."""
    table = gains_table(env.trajectory_names)
    p = env.params

    def init(obs, episode):
        gains = type(table)(*(g[episode.trajectory] for g in table))
        return gains, pid_init(obs)

    def act(carry, obs):
        gains, state = carry
        state, vxy = pid_velocity(state, obs, gains, p.dt, derivative_tau, feedforward)
        velocity = vxy
        if p.action_dims == 3:
            velocity = jnp.concatenate([vxy, landing_vz(*observed_height_dist(obs), p)[None]])
        return (gains, state), env.velocity_to_action(velocity)

    return Controller(init, act)
