"""A stronger classical baseline: Appendix A's PID fed by the Kalman filter's estimate.

Any claim that learning beats PID under noise must beat a filtered PID. This one reads the same
perception as the hybrid policy (the constant-velocity platform filter of `kalman.py`, held
readings skipped), flies Table 2's vertical from the same estimate and, like the hybrid policy,
leaves the vertical command its share of the acceleration bound.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavland_jax.control.base import Controller
from uavland_jax.control.hybrid import HybridStrategy
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.control.pid import gains_table, pid_init, pid_velocity
from uavland_jax.env.uav_landing import UAVLanding


def pid_kf_controller(env: UAVLanding, kalman: KalmanConfig = KalmanConfig(), derivative_tau: float = 2.0,
                      other_row: str = "linear", vertical: str = "rules") -> Controller:
    """Table A1's gains for the episode's trajectory (`other_row`'s outside it), on the filtered
    12-value estimate; `vertical`: Table 2 ("rules") or its "camera" form (hybrid.py)."""
    if env.params.action_dims != 3:
        raise ValueError("the filtered PID needs an env with action_dims=3 (it gives vz itself)")
    p = env.params
    policy = HybridStrategy(p, filter="kalman", kalman=kalman, vertical=vertical)
    table = gains_table(env.trajectory_names, other_row)

    def init(obs, episode):
        gains = type(table)(*(g[episode.trajectory] for g in table))
        belief = policy.perceive_first(obs)
        started = jnp.bool_(False)
        return gains, pid_init(policy.estimate(belief).mean), belief, jnp.zeros(3, jnp.float32), episode.task, started

    def act(carry, obs):
        gains, pid_state, belief, last_command, task, started = carry
        updated = policy.perceive(belief, last_command, obs)
        belief = jax.tree.map(lambda a, b: jnp.where(started, a, b), updated, belief)
        pid_state, vxy = pid_velocity(pid_state, policy.estimate(belief).mean, gains, p.dt, derivative_tau)
        command = policy.command(vxy / p.uav_vxy_max, belief, task)
        return (gains, pid_state, belief, command, task, jnp.bool_(True)), env.velocity_to_action(command)

    return Controller(init, act)
