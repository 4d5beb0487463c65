"""A Kalman filter on the 12 observed values that also uses the UAV's own velocity commands.

Every observed value is measured directly, with the sensor's noise sigma (a property of the
sensor, as a datasheet gives it), so the filter splits exactly into six independent
(position, velocity) filters: UAV and platform, per axis x, y, z. The UAV's mean prediction is
its own motion model driven by the known command (`env.dynamics.uav_step`: lag, acceleration
bound, limits) and its covariance uses the lag's linearisation; the platform's is constant
velocity, its changes left to process noise. With 2 x 2 blocks every operation is elementwise,
which keeps the filter cheap beside the env step. A held observation (bitwise equal to the
previous one: intermittent window or dropout) is not used twice: the filter predicts through.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from uavland_jax.env.dynamics import uav_step
from uavland_jax.env.params import EnvParams
from uavland_jax.env.sensors import noise_mask

# Eq. 1 indices of the six filters' (position, velocity): UAV x, y, z, then platform x, y, z.
POSITION_INDEX = jnp.array([0, 1, 2, 6, 7, 8])
VELOCITY_INDEX = jnp.array([3, 4, 5, 9, 10, 11])


@dataclasses.dataclass(frozen=True)
class KalmanConfig:
    """Process noise of the filter's model and the floor of its measurement noise."""

    uav_vel_std: float = 0.01  # m/s per step: the UAV model's error (its mean follows uav_step exactly)
    platform_accel_std: float = 10.0  # m/s^2: how hard the platform may change velocity, horizontally
    platform_z_accel_std: float = 0.01  # m/s^2: the platform stays on the ground
    floor_std: float = 0.01  # m, m/s: keeps sigma = 0 well conditioned (the filter then follows the sensor)
    platform_top: float | None = 0.0  # m: the landing surface's known height (ground vehicle), None: estimate it
    known_start: bool = True  # the UAV knows it starts at rest at params.start_altitude (§4.3)


@struct.dataclass
class KalmanState:
    mean: jax.Array  # (12,) estimate in Eq. 1 order (m, m/s, z up)
    cov: jax.Array  # (6, 3): each filter's covariance [[a, b], [b, d]] as (a, b, d)
    last_obs: jax.Array  # (12,) the last observation, to recognise a held one


def _measurement_var(noise_std, params: EnvParams, config: KalmanConfig):
    """(position, velocity) measurement variances of the six filters, shape (2, 6)."""
    var = (noise_std * noise_mask(params)) ** 2 + config.floor_std**2
    return var[POSITION_INDEX], var[VELOCITY_INDEX]


def position_var(state: KalmanState) -> jax.Array:
    """(6,) variance of each position estimate (m^2), UAV x, y, z then platform x, y, z."""
    return state.cov[:, 0]


def kalman_init(obs, noise_std, params: EnvParams, config: KalmanConfig = KalmanConfig()) -> KalmanState:
    """The first observation, with the sensor's variance; the platform, a ground vehicle, is
    known not to move vertically."""
    r_pos, r_vel = _measurement_var(noise_std, params, config)
    r_vel = r_vel.at[5].set(config.floor_std**2)
    mean = obs.at[11].set(0.0)
    if config.platform_top is not None:
        r_pos, mean = r_pos.at[5].set(config.floor_std**2), mean.at[8].set(config.platform_top)
    if config.known_start:
        r_pos, mean = r_pos.at[2].set(config.floor_std**2), mean.at[2].set(params.start_altitude)
        r_vel, mean = r_vel.at[0:3].set(config.floor_std**2), mean.at[3:6].set(0.0)
    cov = jnp.stack([r_pos, jnp.zeros(6), r_vel], axis=-1)
    return KalmanState(mean=mean, cov=cov, last_obs=obs)


def kalman_predict(state: KalmanState, command, params: EnvParams, config: KalmanConfig = KalmanConfig()):
    """One dt ahead, given the velocity command (m/s, our frame) the UAV was sent."""
    m, dt = state.mean, params.dt
    uav_pos, uav_vel = uav_step(m[0:3], m[3:6], command, params)
    plat_vel = m[9:12]
    plat_pos = m[6:9] + dt * plat_vel
    mean = jnp.concatenate([uav_pos, uav_vel, plat_pos, plat_vel])

    # F = [[1, dt * e], [0, e]] with e the fraction of velocity the lag keeps (1 for the platform);
    # Q = q^2 [[dt^2, dt], [dt, 1]]: velocity noise, integrated semi-implicitly into the position.
    e = jnp.array([jnp.exp(-dt / params.tau)] * 3 + [1.0] * 3, jnp.float32)
    q = jnp.array([config.uav_vel_std] * 3 + [config.platform_accel_std * dt] * 2
                  + [config.platform_z_accel_std * dt], jnp.float32) ** 2
    a, b, d = state.cov[:, 0], state.cov[:, 1], state.cov[:, 2]
    c = dt * e
    cov = jnp.stack([a + 2 * c * b + c * c * d + q * dt * dt, e * b + c * e * d + q * dt, e * e * d + q], axis=-1)
    return state.replace(mean=mean, cov=cov)


def kalman_correct(state: KalmanState, obs, noise_std, params: EnvParams, config: KalmanConfig = KalmanConfig()):
    """Fuses a new observation, unless the sensor held the previous one."""
    r_pos, r_vel = _measurement_var(noise_std, params, config)
    a, b, d = state.cov[:, 0], state.cov[:, 1], state.cov[:, 2]
    det = (a + r_pos) * (d + r_vel) - b * b
    # K = P S^-1 for S = P + R, written out for 2 x 2 blocks.
    k11, k12 = (a * (d + r_vel) - b * b) / det, b * r_pos / det
    k21, k22 = b * r_vel / det, (d * (a + r_pos) - b * b) / det
    innov_p = obs[POSITION_INDEX] - state.mean[POSITION_INDEX]
    innov_v = obs[VELOCITY_INDEX] - state.mean[VELOCITY_INDEX]
    mean = state.mean.at[POSITION_INDEX].add(k11 * innov_p + k12 * innov_v)
    mean = mean.at[VELOCITY_INDEX].add(k21 * innov_p + k22 * innov_v)
    # (I - K) P, symmetrised.
    new_a = (1 - k11) * a - k12 * b
    new_b = 0.5 * (((1 - k11) * b - k12 * d) + (-k21 * a + (1 - k22) * b))
    new_d = -k21 * b + (1 - k22) * d
    corrected = KalmanState(mean=mean, cov=jnp.stack([new_a, new_b, new_d], axis=-1), last_obs=obs)
    held = jnp.all(obs == state.last_obs)
    return jax.tree.map(lambda kept, new: jnp.where(held, kept, new), state, corrected)


def kalman_step(state: KalmanState, command, obs, noise_std, params: EnvParams, config: KalmanConfig = KalmanConfig()):
    """Predict with the command, then correct with the observation that followed it."""
    return kalman_correct(kalman_predict(state, command, params, config), obs, noise_std, params, config)
