"""Platform trajectories, and the registry through which a user adds their own.

A trajectory is two pure JAX functions over the platform's horizontal state (m, m/s, world frame):

    init(u, pos, params) -> (pos, vel, aux)
    step(aux, pos, vel, u, params) -> (aux, vel)

`u` holds independent U(0, 1) draws (INIT_RANDOMS for init, STEP_RANDOMS for step), `pos` and
`vel` have shape (2,), `aux` is the trajectory's private state of shape (AUX_SIZE,), `params`
the env's EnvParams. (`uavland_jax.env.random.normal(u)` gives Gaussians, at a price: on CPU an
inverse CDF in the step costs more than the rest of a trajectory.) `step` returns the velocity for
the next dt; the environment then clips it to the platform's speed limits, reflects it at the
arena walls and integrates the position.
`register_trajectory` adds a trajectory by name; environments built afterwards can use it.
`load_trajectory_module` imports a user's file or module that registers some (train.py's and
eval.py's --trajectory-module).
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from uavland_jax.checks import first_line

AUX_SIZE = 8
STEP_RANDOMS = 3
INIT_RANDOMS = 4


class Trajectory(NamedTuple):
    init: Callable
    step: Callable


_REGISTRY: dict[str, Trajectory] = {}


def register_trajectory(name: str, init: Callable, step: Callable, overwrite: bool = False) -> None:
    """Adds a trajectory; environments constructed after this call can name it. Both functions
    are traced once on placeholder inputs: a definition of the wrong form is refused with a
    ValueError naming the trajectory and the form expected."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a trajectory's name must be a non-empty string, got {name!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"trajectory {name!r} is already registered (pass overwrite=True to replace it)")
    for role, fn in (("init", init), ("step", step)):
        if not callable(fn):
            raise ValueError(f"trajectory {name!r}: {role} must be a function, got {fn!r}")
    previous = _REGISTRY.get(name)
    _REGISTRY[name] = Trajectory(init, step)
    try:
        _check_form(name, init, step)
    except ValueError:
        if previous is None:
            del _REGISTRY[name]
        else:
            _REGISTRY[name] = previous
        raise


def _check_form(name: str, init: Callable, step: Callable) -> None:
    """Traces init and step on placeholders and checks what they return."""
    from uavland_jax.env.params import EnvParams  # params validates names against this registry

    params = EnvParams(trajectory=name)
    f32 = jnp.float32
    vector, aux, u_init, u_step = (jax.ShapeDtypeStruct(shape, f32) for shape in ((2,), (AUX_SIZE,), (INIT_RANDOMS,),
                                                                                   (STEP_RANDOMS,)))
    checks = (("init", "init(u, pos, params) -> (pos, vel, aux)", lambda u, p: init(u, p, params), (u_init, vector),
               ((2,), (2,), (AUX_SIZE,))),
              ("step", "step(aux, pos, vel, u, params) -> (aux, vel)", lambda a, p, v, u: step(a, p, v, u, params),
               (aux, vector, vector, u_step), ((AUX_SIZE,), (2,))))
    for role, form, fn, inputs, shapes in checks:
        expected = f"{form}, shapes {', '.join(str(s) for s in shapes)}, floating point"
        try:
            out = jax.eval_shape(fn, *inputs)
        except Exception as error:  # whatever the user's code raised while traced
            raise ValueError(f"trajectory {name!r}: {role} failed when traced ({first_line(error)}); "
                             f"expected {expected}") from None
        leaves = out if isinstance(out, (tuple, list)) else (out,)
        ok = len(leaves) == len(shapes) and all(
            hasattr(x, "shape") and tuple(x.shape) == s and jnp.issubdtype(x.dtype, jnp.floating)
            for x, s in zip(leaves, shapes))
        if not ok:
            got = ", ".join(f"{getattr(x, 'shape', type(x).__name__)} {getattr(x, 'dtype', '')}".strip()
                            for x in leaves)
            raise ValueError(f"trajectory {name!r}: {role} returned ({got}); expected {expected}")


_LOADED: set[str] = set()  # the modules load_trajectory_module imported (each once a process)


def trajectory_module_name(spec: str) -> str:
    """How a run records `spec`: a file as its absolute path (so that a run found again from
    another folder still finds it), a module by its dotted name."""
    return str(Path(spec).resolve()) if spec.endswith(".py") or Path(spec).is_file() else spec


def load_trajectory_module(spec: str) -> None:
    """Imports the file (a path) or module (a dotted name) `spec`, which registers trajectories
    with register_trajectory; a file or module already imported is not imported again.
    ValueError, in one line, if it is missing or fails."""
    name = trajectory_module_name(spec)
    if name in _LOADED:
        return
    is_file = name.endswith(".py") or Path(name).is_file()
    if is_file and not Path(name).is_file():
        raise ValueError(f"trajectory module {spec} not found (no such file)")
    try:
        if is_file:
            module_spec = importlib.util.spec_from_file_location(f"uavland_trajectories_{Path(name).stem}", name)
            module_spec.loader.exec_module(importlib.util.module_from_spec(module_spec))
        else:
            importlib.import_module(name)
    except ModuleNotFoundError as error:
        raise ValueError(f"trajectory module {spec} not found ({error})") from None
    except (Exception, SystemExit) as error:  # whatever the user's code raised or exited with (refusals included)
        raise ValueError(f"trajectory module {spec} failed: {first_line(error)}") from None
    _LOADED.add(name)


def registered_trajectories() -> tuple[str, ...]:
    """Names in registration order; an env's trajectory index is a position in this tuple."""
    return tuple(_REGISTRY)


def get_trajectory(name: str) -> Trajectory:
    return _REGISTRY[name]


def reflect_at_walls(pos, vel, params):
    """Turns velocity components that would carry pos out of the arena within dt back inwards."""
    half = jnp.asarray(params.half_arena, jnp.float32)
    ahead = pos + vel * params.dt
    vel = jnp.where(ahead > half, -jnp.abs(vel), vel)
    return jnp.where(ahead < -half, jnp.abs(vel), vel)


def _lerp(u, bounds):
    return bounds[0] + (bounds[1] - bounds[0]) * u


def _no_aux():
    return jnp.zeros(AUX_SIZE, jnp.float32)


# linear: constant velocity, random heading, reflected at the walls.
def linear_init(u, pos, params):
    heading = 2 * jnp.pi * u[0]
    speed = _lerp(u[1], params.linear_speed)
    return pos, speed * jnp.stack([jnp.cos(heading), jnp.sin(heading)]), _no_aux()


def linear_step(aux, pos, vel, u, params):
    return aux, vel


# circular: random centre, radius and speed, the whole circle inside the arena. The phase is
# kept as a unit vector and turned by a fixed rotation each step (no sin/cos in the hot step).
def circular_init(u, pos, params):
    radius = _lerp(u[0], params.circle_radius)
    speed = _lerp(u[1], params.circle_speed)
    direction = jnp.where(u[2] < 0.5, -1.0, 1.0)
    half = jnp.asarray(params.half_arena, jnp.float32)
    room = half - radius - 0.5
    centre = jnp.clip(pos, -room, room)
    phase = 2 * jnp.pi * u[3]
    turn = direction * speed / radius * params.dt
    unit = jnp.stack([jnp.cos(phase), jnp.sin(phase)])
    aux = jnp.concatenate([centre, radius[None], unit, jnp.stack([jnp.cos(turn), jnp.sin(turn)]), jnp.zeros(1)])
    tangent = (direction * speed) * jnp.stack([-unit[1], unit[0]])
    return centre + radius * unit, tangent, aux


def circular_step(aux, pos, vel, u, params):
    centre, radius, (c, s), (ct, st) = aux[:2], aux[2], aux[3:5], aux[5:7]
    unit = jnp.stack([c * ct - s * st, s * ct + c * st])
    unit = unit * jax.lax.rsqrt(jnp.sum(unit**2))  # keep it a unit vector over long episodes
    # The chord velocity lands exactly on the circle, so integration never drifts off it.
    target = centre + radius * unit
    return aux.at[3:5].set(unit), (target - pos) / params.dt


# random1: a new target velocity at Poisson times, approached with bounded acceleration.
def random1_init(u, pos, params):
    vel = params.platform_v_max * (2 * u[:2] - 1)
    return pos, vel, _no_aux().at[:2].set(vel)


def random1_step(aux, pos, vel, u, params):
    redraw = u[0] < params.random1_rate * params.dt
    fresh = params.platform_v_max * (2 * u[1:3] - 1)
    target = jnp.where(redraw, fresh, aux[:2])
    target = reflect_at_walls(pos, target, params)
    change = target - vel
    max_change = params.random1_accel * params.dt
    norm = jnp.sqrt(jnp.sum(change**2))
    change = change * jnp.minimum(1.0, max_change / jnp.maximum(norm, 1e-9))
    return aux.at[:2].set(target), vel + change


# random2: Ornstein-Uhlenbeck velocity, a rougher continuous random process. The kicks are
# uniform with the Gaussian kick's variance: summed over a few steps they are Gaussian (central
# limit), and they skip an inverse CDF in the hot step.
def random2_init(u, pos, params):
    return pos, params.platform_v_max * (2 * u[:2] - 1), _no_aux()


def random2_step(aux, pos, vel, u, params):
    theta, sigma, dt = params.random2_theta, params.random2_sigma, params.dt
    kick = sigma * jnp.sqrt(3.0 * dt) * (2.0 * u[:2] - 1.0)
    return aux, vel - theta * vel * dt + kick


register_trajectory("linear", linear_init, linear_step)
register_trajectory("circular", circular_init, circular_step)
register_trajectory("random1", random1_init, random1_step)
register_trajectory("random2", random2_init, random2_step)

# The paper's four (Table A1), in the order their gains, tables and indices use.
PAPER_TRAJECTORIES = registered_trajectories()
