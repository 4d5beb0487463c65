"""Point-mass UAV and platform kinematics (m, m/s, world frame, z up)."""

import jax.numpy as jnp

from uavland_jax.env.params import EnvParams
from uavland_jax.env.trajectories import reflect_at_walls


def velocity_limits(params: EnvParams):
    """(low, high) bounds of the UAV velocity, shape (3,) each, our frame."""
    vz_low, vz_high = params.vz_up_limits
    v = params.uav_vxy_max
    return jnp.array([-v, -v, vz_low], jnp.float32), jnp.array([v, v, vz_high], jnp.float32)


def lag_gain(params: EnvParams) -> float:
    """Acceleration per m/s of command error (1/s) of the exactly discretised first-order lag."""
    return (1.0 - jnp.exp(-params.dt / params.tau)) / params.dt


def uav_step(pos, vel, command, params: EnvParams):
    """One dt of the UAV: the velocity follows the (clipped) command through a first-order lag
    of time constant tau, exactly discretised, with the acceleration norm bounded by accel_max;
    then the velocity limits; then semi-implicit Euler for the position. The ground is z = 0."""
    low, high = velocity_limits(params)
    command = jnp.clip(command, low, high)
    accel = lag_gain(params) * (command - vel)
    norm = jnp.sqrt(jnp.sum(accel**2))
    accel = accel * jnp.minimum(1.0, params.accel_max / jnp.maximum(norm, 1e-9))
    vel = jnp.clip(vel + accel * params.dt, low, high)
    pos = pos + vel * params.dt
    return pos.at[2].set(jnp.maximum(pos[2], 0.0)), vel


def platform_step(pos, vel, params: EnvParams):
    """One dt of the platform given the trajectory's velocity: speed limits, walls, integration."""
    vel = jnp.clip(vel, -params.platform_v_max, params.platform_v_max)
    vel = reflect_at_walls(pos, vel, params)
    half = jnp.asarray(params.half_arena, jnp.float32)
    pos = jnp.clip(pos + vel * params.dt, -half, half)
    return pos, vel
