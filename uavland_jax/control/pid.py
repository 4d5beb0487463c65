"""The PID baseline of Appendix A: V = kI * dP + kP * dV + kD * da, Table A1 gains.

dP, dV, da are platform minus UAV position, velocity and acceleration, all from the observation.
Our reading of the ambiguous law (see docs/modelling.md):
- V is a correction on top of the observed platform velocity (feed-forward). Read as an absolute
  command, the law leaves a steady lag of v_platform / kI behind a moving platform (0.86 m at
  3 m/s with kI = 3.5, outside the 0.8 m landing radius), which contradicts the paper's 97 %
  landing on the linear trajectory. `feedforward=False` gives the literal reading.
- da is the finite difference of dV through a first-order low-pass filter (time constant
  `derivative_tau`, 2 s by default). A raw difference multiplies the sensor noise by 1/dt = 20,
  and at 20 Hz a lightly filtered derivative with Table A1's kD makes the velocity loop ring at
  the Nyquist frequency, held only by the acceleration bound: at 0.2 s the UAV's mean
  |acceleration| while following a linear or circular platform at sigma 0 was about 6.5 m/s^2,
  at 2 s 0.4-0.8 m/s^2 (benchmarked in docs/modelling.md).
With a first-order UAV (time constant tau) and a constant-velocity platform, the error obeys
(tau + kD) e'' + (1 + kP) e' + kI e = 0, stable for every gain set of Table A1.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from flax import struct

# Table A1: (kP, kD, kI) per trajectory.
TABLE_A1 = {
    "linear": (5.0, 3.0, 3.5),
    "circular": (8.0, 3.0, 3.5),
    "random1": (2.5, 5.0, 0.3),
    "random2": (4.0, 3.5, 1.0),
}


class PIDGains(NamedTuple):
    kp: jnp.ndarray
    kd: jnp.ndarray
    ki: jnp.ndarray


@struct.dataclass
class PIDState:
    prev_dv: jnp.ndarray  # (2,) last velocity difference, m/s
    accel: jnp.ndarray  # (2,) filtered acceleration difference, m/s^2


def gains_table(trajectory_names, default: str = "linear") -> PIDGains:
    """Gains per trajectory index; a trajectory outside Table A1 gets the `default` row (Appendix A
    tunes one row per trajectory of the paper; a new trajectory has none: eval.py --pid-row picks)."""
    if default not in TABLE_A1:
        raise ValueError(f"the PID's row for other trajectories must be one of Table A1's {tuple(TABLE_A1)}, "
                         f"got {default!r}")
    rows = jnp.array([TABLE_A1.get(name, TABLE_A1[default]) for name in trajectory_names], jnp.float32)
    return PIDGains(rows[:, 0], rows[:, 1], rows[:, 2])


def differences(obs):
    """(dP, dV): platform minus UAV, horizontal, from the observation."""
    return obs[..., 6:8] - obs[..., 0:2], obs[..., 9:11] - obs[..., 3:5]


def pid_init(obs) -> PIDState:
    _, dv = differences(obs)
    return PIDState(prev_dv=dv, accel=jnp.zeros_like(dv))


def pid_velocity(state: PIDState, obs, gains: PIDGains, dt: float, derivative_tau: float = 2.0,
                 feedforward: bool = True):
    """One PID step: (new state, horizontal velocity command in m/s)."""
    dp, dv = differences(obs)
    alpha = dt / (derivative_tau + dt)
    accel = state.accel + alpha * ((dv - state.prev_dv) / dt - state.accel)
    command = gains.ki * dp + gains.kp * dv + gains.kd * accel
    if feedforward:
        command = command + obs[..., 9:11]
    return PIDState(prev_dv=dv, accel=accel), command
