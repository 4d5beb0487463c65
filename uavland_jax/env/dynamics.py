"""UAV and platform kinematics (m, m/s, world frame, z up), and the wind's push on the UAV.

Wind model: linear (rotor) drag, the acceleration drag_coeff * (w - v) toward the air's velocity
w. The vehicle's velocity loop was tuned in still air (its closed loop is the plant below), so it
already cancels the still-air part -drag_coeff * v; what the wind adds is drag_coeff * w, an
acceleration the loop does not see coming. With a constant command c the velocity settles at
c + drag_coeff * w / lag_gain (0.55 m/s downwind per 4 m/s of wind with the defaults): a steady
offset the controller must cancel, and gusts a transient one. drag_coeff = 0.5 1/s is the order
of the rotor-drag coefficients identified on small quadrotors (about 0.4-0.5 1/s per unit mass).
Gusts: one first-order Gauss-Markov process per horizontal axis (Dryden's longitudinal form, used
for both axes) with std gust_intensity * the steady speed U and correlation time gust_length / U:
frozen turbulence carried past a hovering UAV. Dryden's low-altitude model (MIL-F-8785C) at
h = 5 m (16.4 ft) gives sigma_u / W = 1 / (0.177 + 0.000823 h)^0.4 * 0.1 = 0.19 and
L_u = h / (0.177 + 0.000823 h)^1.2 = 36.6 m, so 9.2 s at 4 m/s.
"""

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


GRAVITY = 9.81  # m/s^2


def norm_bounded(v, bound):
    """`v` scaled so that its norm is at most `bound`, its direction kept."""
    norm = jnp.sqrt(jnp.sum(v**2))
    return v * jnp.minimum(1.0, bound / jnp.maximum(norm, 1e-9))


def uav_step(pos, vel, command, params: EnvParams, push=None):
    """One dt of the point-mass UAV: the velocity follows the (clipped) command through a
    first-order lag of time constant tau, exactly discretised, with the acceleration norm bounded
    by accel_max; `push` (m/s^2, (3,), the wind's) adds to it; then the velocity limits; then
    semi-implicit Euler for the position. The ground is z = 0."""
    low, high = velocity_limits(params)
    command = jnp.clip(command, low, high)
    accel = norm_bounded(lag_gain(params) * (command - vel), params.accel_max)
    return _integrate(pos, vel, accel if push is None else accel + push, low, high, params)


def attitude_step(pos, vel, tilt, command, params: EnvParams, push=None):
    """One dt of the UAV with an attitude loop (plant "attitude"): the same velocity loop asks for
    the acceleration lag_gain * (command - v); the vehicle makes its horizontal part by tilting
    its thrust. The tilt vector (rad, (2,), pointing where the thrust leans) follows the tilt that
    would give that acceleration at hover thrust, bounded by tilt_max_deg, through a first-order
    lag of attitude_tau; the thrust (bounded in [0, thrust_max_g * g]) gives the vertical
    acceleration asked, so the horizontal acceleration is (g + a_z) tan(tilt). Returns
    (pos, vel, tilt)."""
    low, high = velocity_limits(params)
    command = jnp.clip(command, low, high)
    want = lag_gain(params) * (command - vel)
    want_xy = jnp.sqrt(jnp.sum(want[:2] ** 2))
    angle_cmd = jnp.minimum(jnp.arctan2(want_xy, GRAVITY), jnp.deg2rad(params.tilt_max_deg))
    tilt_cmd = angle_cmd * want[:2] / jnp.maximum(want_xy, 1e-9)
    tilt = tilt + (1.0 - jnp.exp(-params.dt / params.attitude_tau)) * (tilt_cmd - tilt)
    angle = jnp.sqrt(jnp.sum(tilt**2))
    thrust = jnp.clip((GRAVITY + want[2]) / jnp.cos(angle), 0.0, params.thrust_max_g * GRAVITY)
    lean = thrust * jnp.sin(angle) * tilt / jnp.maximum(angle, 1e-9)
    accel = jnp.concatenate([lean, (thrust * jnp.cos(angle) - GRAVITY)[None]])
    pos, vel = _integrate(pos, vel, accel if push is None else accel + push, low, high, params)
    return pos, vel, tilt


def _integrate(pos, vel, accel, low, high, params: EnvParams):
    vel = jnp.clip(vel + accel * params.dt, low, high)
    pos = pos + vel * params.dt
    return pos.at[2].set(jnp.maximum(pos[2], 0.0)), vel


def wind_push(wind, gust, params: EnvParams):
    """The wind's acceleration on the UAV (m/s^2, (3,)) for the air's horizontal velocity
    wind + gust (m/s, (2,) each)."""
    return jnp.concatenate([params.drag_coeff * (wind + gust), jnp.zeros(1, jnp.float32)])


def gust_law(speed, params: EnvParams):
    """(std per axis, correlation time) of the gusts in a steady wind of `speed` (m/s)."""
    return params.gust_intensity * speed, params.gust_length / jnp.maximum(speed, 1e-3)


def gust_step(gust, gust_std, gust_tau, gauss, params: EnvParams):
    """One dt of the first-order Gauss-Markov gusts (exact discretisation: stationary std
    gust_std, correlation time gust_tau) from standard normal draws `gauss` (2,)."""
    keep = jnp.exp(-params.dt / gust_tau)
    return keep * gust + gust_std * jnp.sqrt(1.0 - keep * keep) * gauss


def platform_step(pos, vel, params: EnvParams):
    """One dt of the platform given the trajectory's velocity: speed limits, walls, integration."""
    vel = jnp.clip(vel, -params.platform_v_max, params.platform_v_max)
    vel = reflect_at_walls(pos, vel, params)
    half = jnp.asarray(params.half_arena, jnp.float32)
    pos = jnp.clip(pos + vel * params.dt, -half, half)
    return pos, vel
