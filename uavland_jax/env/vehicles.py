"""crazyflow's flight-identified quadrotors as plants of the env (the `crazyflow` extra).

A vehicle is crazyflow's `so_rpy_rotor_drag` model (second-order roll, pitch and yaw response to
the commanded attitude, first-order thrust lag, linear body drag, identified from flight data) of
one of its drones, flown by crazyflow's Mellinger state controller (the Crazyflie firmware's), both
called as pure functions inside our jitted step: no crazyflow `Sim` object. Rates as crazyflow's
Sim defaults: the state controller at 100 Hz, the dynamics at 500 Hz, explicit Euler (the
quaternion through its rotation vector), the collective thrust clipped to the motors' range.

Our 20 Hz velocity command is the controller's velocity setpoint. Its position setpoint is the
command integrated at the controller's rate and kept within `setpoint_leash` of the vehicle: the
position and integral terms then act as a bounded integral of the velocity error, which removes
the steady offset that drag and the thrust model's mismatch leave (a held setpoint, the leash 0,
gives 1.73 m/s for 2 m/s on hb_x500 and sinks 0.2 m/s in hover) without the windup that a free
integrated setpoint gives (3.09 m/s peak for a 2 m/s step). docs/vehicles.md has the figures.

Randomisation (EnvParams.vehicle_spread = s): each episode scales the drone's mass, thrust limit,
attitude response rate (the second-order model's natural frequency) and drag by its own draw from
U(1 - s, 1 + s) (EpisodeParams.vehicle.factors, traced: one batch mixes them); its controller keeps the
nominal values, as firmware tuned for the nominal vehicle would.

Wind: the vehicle's own identified drag acts on its air-relative velocity, so the wind adds the
force -R D R^T w (D the body drag matrix, R body to world, w the air's velocity).

Ground effect (EnvParams.ground_effect): near z = 0 the rotors' thrust grows by ground_effect's
ratio, from the drone's ROTORS (crazyflow's identified models have no ground term).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import os
import sys

import jax
import jax.numpy as jnp
from flax import struct

from uavland_jax.checks import require

DRONES = ("hb_x500", "cf2x_L250", "cf2x_P250", "cf2x_T350", "cf21B_500")  # crazyflow's, with so_rpy_rotor_drag
STATE_HZ, DYNAMICS_HZ = 100, 500  # crazyflow Sim's default rates: the state controller's, the dynamics'
EXTRA = "pip install 'uavland_jax[crazyflow]'"
SPREAD = ("mass", "thrust limit", "attitude rate", "drag")  # what EpisodeParams.vehicle.factors scale, in order
# Each drone's rotor radius and its rotors' height above the ground when it stands on it (m), for the
# ground effect, from crazyflow's drone models (crazyflow/drones/*.xml: prop_radius; the propeller
# bodies' height above the centre of mass plus the collision box's depth below it) and, for the X500's
# radius, its 10-inch (1045) propellers. z = 0 is the vehicle standing on the ground or the deck.
ROTORS = {"hb_x500": (0.127, 0.069 + 0.08), "cf2x_L250": (0.02355, 0.012 + 0.02), "cf2x_P250": (0.0234, 0.012 + 0.02),
          "cf2x_T350": (0.0254, 0.015 + 0.02), "cf21B_500": (0.0275, 0.012 + 0.02)}


@struct.dataclass
class Body:
    """What a crazyflow vehicle carries beside position and velocity (our frame)."""

    quat: jax.Array  # (4,) xyzw, body to world
    ang_vel: jax.Array  # (3,) rad/s, body frame
    thrust: jax.Array  # (4,) N, the thrust state (crazyflow's rotor_vel slot; its first entry is used)
    pos_err_i: jax.Array  # (3,) m s, the Mellinger controller's integral of the position error
    setpoint: jax.Array  # (3,) m, the position setpoint (module docstring)


@dataclasses.dataclass(frozen=True)
class Vehicle:
    """One drone's identified dynamics and controller parameters, as float32 arrays."""

    name: str
    dynamics: dict  # keyword parameters of crazyflow's so_rpy_rotor_drag.dynamics
    control: dict  # keyword parameters of crazyflow's mellinger.state2attitude
    thrust_range: tuple[float, float]  # N, collective
    hover_thrust: float  # N, the thrust state that holds the vehicle still
    rotors: tuple[float, float]  # m: ROTORS' radius and height above the ground at z = 0


def available() -> bool:
    """Whether the crazyflow extra is installed."""
    import importlib.util

    return importlib.util.find_spec("crazyflow") is not None


def require_available(name: str) -> None:
    require(available(), f"vehicle {name!r} needs crazyflow, which is not installed: {EXTRA}")
    require("scipy" not in sys.modules or os.environ.get("SCIPY_ARRAY_API") == "1",
            f"vehicle {name!r} needs SciPy's array API: set SCIPY_ARRAY_API=1 before Python starts "
            "(or import uavland_jax before anything imports SciPy)")


@functools.cache
def _crazyflow():
    """crazyflow's functions (imported once, quietly: mujoco's optional backends print on import)."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        import crazyflow  # noqa: F401  (sets SCIPY_ARRAY_API before SciPy loads, where it can)
        from crazyflow.control.core import load_fn_params as control_params
        from crazyflow.control.mellinger import state2attitude
        from crazyflow.dynamics.core import load_fn_params as dynamics_params
        from crazyflow.dynamics.core import load_params
        from crazyflow.dynamics.so_rpy_rotor_drag import dynamics
    return dynamics, state2attitude, dynamics_params, control_params, load_params


@functools.cache
def load(name: str) -> Vehicle:
    """Drone `name` of DRONES (ValueError when crazyflow is missing)."""
    require(name in DRONES, f"unknown vehicle {name!r}; crazyflow's: {', '.join(DRONES)}")
    require_available(name)
    dynamics, state2attitude, dynamics_params, control_params, load_params = _crazyflow()
    f32 = lambda params: {k: jnp.asarray(v, jnp.float32) for k, v in params.items()}  # noqa: E731
    every = load_params("so_rpy_rotor_drag", name)
    low, high = 4 * float(every["thrust_min"]), 4 * float(every["thrust_max"])
    hover = float(every["mass"]) * 9.81 / float(every["cmd_f_coef"])
    return Vehicle(name, f32(dynamics_params(dynamics, name)), f32(control_params(state2attitude, name)),
                   (low, high), hover, ROTORS[name])


def initial_body(pos: jax.Array, vehicle: Vehicle) -> Body:
    """Level, still, at hover thrust, its setpoint where it is."""
    return Body(quat=jnp.array([0.0, 0.0, 0.0, 1.0], jnp.float32), ang_vel=jnp.zeros(3, jnp.float32),
                thrust=jnp.full(4, vehicle.hover_thrust, jnp.float32), pos_err_i=jnp.zeros(3, jnp.float32),
                setpoint=jnp.asarray(pos, jnp.float32))


def spread_factors(u: jax.Array, spread: float) -> jax.Array:
    """The SPREAD multipliers (4,) from U(0, 1) draws `u` (4,): uniform in [1 - spread, 1 + spread]."""
    return 1.0 + spread * (2.0 * u - 1.0)


def _scaled(vehicle: Vehicle, factors):
    """(dynamics parameters, highest collective thrust) of `vehicle` scaled by `factors` (SPREAD)."""
    params, high = dict(vehicle.dynamics), vehicle.thrust_range[1]
    if factors is None:
        return params, high
    mass, thrust, rate, drag = factors
    params["mass"] = params["mass"] * mass
    params["rpy_coef"] = params["rpy_coef"] * rate**2
    params["cmd_rpy_coef"] = params["cmd_rpy_coef"] * rate**2
    params["rpy_rates_coef"] = params["rpy_rates_coef"] * rate
    params["drag_matrix"] = params["drag_matrix"] * drag
    return params, high * thrust


def ground_effect(height, radius):
    """Cheeseman and Bennett's ratio of a rotor's thrust in ground effect to its thrust out of it,
    1 / (1 - (R / 4h)^2), at `height` h above the ground; below h = R / 2, where the model no
    longer holds, its value there (4/3)."""
    h = jnp.maximum(height, 0.5 * radius)
    return 1.0 / (1.0 - (radius / (4.0 * h)) ** 2)


def vehicle_step(pos, vel, body: Body, command, vehicle: Vehicle, dt: float, leash: float, air=None, factors=None,
                 rate: int = DYNAMICS_HZ, near_ground: bool = False):
    """`dt` s of the vehicle flying velocity `command` (m/s, (3,)), its dynamics integrated at
    `rate` Hz (a multiple of STATE_HZ); `air` (m/s, (3,)) the air's velocity, None for still air;
    `factors` (4,) the episode's SPREAD multipliers, None for the nominal vehicle; `near_ground`:
    the rotors' thrust grows by ground_effect near z = 0 (the deck and the ground are one plane).
    Returns (pos, vel, body); the ground is z = 0 (a vehicle that reaches it stops there, as in
    crazyflow's Sim)."""
    dynamics, state2attitude, *_ = _crazyflow()
    from jax.scipy.spatial.transform import Rotation

    params, high = _scaled(vehicle, factors)
    low = vehicle.thrust_range[0]
    h = 1.0 / rate
    target = jnp.concatenate([jnp.zeros(3), jnp.array([0.0, 0.0, 0.0, 1.0]), jnp.zeros(3)])  # acc, yaw 0, rates

    def control(_, carry):
        pos, vel, body = carry
        setpoint = pos + jnp.clip(body.setpoint + command / STATE_HZ - pos, -leash, leash)
        cmd = jnp.concatenate([setpoint, command, target]).astype(jnp.float32)
        rpyt, pos_err_i = state2attitude(pos, body.quat, vel, cmd, body.pos_err_i, STATE_HZ, **vehicle.control)
        rpyt = rpyt.at[3].set(jnp.clip(rpyt[3], low, high))

        def physics(_, state):
            pos, quat, vel, ang_vel, thrust = state
            forces, rot = [], Rotation.from_quat(quat).as_matrix()
            if air is not None:  # the identified drag on the air-relative velocity (module docstring)
                forces.append(-rot @ (params["drag_matrix"] @ (rot.T @ air)))
            if near_ground:  # the extra thrust, along the body's z axis
                radius, above = vehicle.rotors
                lift = params["acc_coef"] + params["cmd_f_coef"] * thrust[0]
                forces.append((ground_effect(pos[2] + above, radius) - 1.0) * lift * rot[:, 2])
            force = sum(forces[1:], forces[0]) if forces else None
            d_pos, _, d_vel, d_ang_vel, d_thrust = dynamics(pos, quat, vel, ang_vel, rpyt, thrust, force, **params)
            quat = (Rotation.from_quat(quat) * Rotation.from_rotvec(ang_vel * h)).as_quat()
            return pos + d_pos * h, quat, vel + d_vel * h, ang_vel + d_ang_vel * h, thrust + d_thrust * h

        state = (pos, body.quat, vel, body.ang_vel, body.thrust)
        pos, quat, vel, ang_vel, thrust = jax.lax.fori_loop(0, rate // STATE_HZ, physics, state)
        down = pos[2] < 0.0
        pos, vel = pos.at[2].set(jnp.maximum(pos[2], 0.0)), jnp.where(down, 0.0, vel)
        return pos, vel, Body(quat, ang_vel, thrust, pos_err_i, setpoint)

    steps = round(dt * STATE_HZ)
    return jax.lax.fori_loop(0, steps, control, (pos, vel, body))


def tilt(body: Body) -> jax.Array:
    """The angle between the body's z axis and the vertical (rad)."""
    q = body.quat
    cos = 1.0 - 2.0 * (q[0] ** 2 + q[1] ** 2)  # R[2, 2] of a unit quaternion
    return jnp.arccos(jnp.clip(cos, -1.0, 1.0))


def thrust_axis(body: Body) -> jax.Array:
    """The body z axis's horizontal components (2,): where the thrust leans."""
    x, y, z, w = body.quat
    return jnp.stack([2.0 * (x * z + w * y), 2.0 * (y * z - w * x)])


def crazyflow_sim(name: str, worlds: int = 1):
    """crazyflow's own `Sim` of drone `name` with this module's model and rates (to check against)."""
    from crazyflow import Sim

    return Sim(n_worlds=worlds, drone=name, dynamics="so_rpy_rotor_drag", control="state", freq=DYNAMICS_HZ,
               state_freq=STATE_HZ)
