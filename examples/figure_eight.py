"""A figure-eight platform trajectory of your own, for train.py and eval.py:

    python train.py --trajectory-module examples/figure_eight.py --trajectory figure8 --run-dir runs/figure8
    python eval.py --checkpoint runs/figure8 --trajectories figure8 linear
    python eval.py --checkpoint runs/ddpg --trajectory-module examples/figure_eight.py --trajectories figure8

The platform runs a lemniscate of Gerono around the point where it spawned: y = A sin(w t) along
the arena's long side, x = (A / 2) sin(2 w t) across it, A = 8 m, its centre moved in from the
walls where needed so that the whole eight lies inside the arena. Its speed peaks at PEAK_SPEED where the path crosses
itself (there |v| = sqrt(2) A w) and falls to sqrt(7/32) PEAK_SPEED (1.87 m/s) on the way round
each loop (measured over 64 episodes: 4.00 and 1.87 m/s, never clipped by the env).
The phase starts at random and the eight runs either way round.
"""

import jax.numpy as jnp

from uavland_jax import register_trajectory

AMPLITUDE = 8.0  # m, half the eight's length (along y)
PEAK_SPEED = 4.0  # m/s, where the path crosses itself
OMEGA = PEAK_SPEED / (jnp.sqrt(2.0) * AMPLITUDE)  # rad/s


def _offset(phase):
    return AMPLITUDE * jnp.stack([0.5 * jnp.sin(2 * phase), jnp.sin(phase)])


def _velocity(phase, direction):
    return direction * AMPLITUDE * OMEGA * jnp.stack([jnp.cos(2 * phase), jnp.cos(phase)])


def init(u, pos, params):
    """u[0]: the starting phase; u[1]: which way round. aux = (centre x, centre y, phase, direction, 0...)."""
    phase, direction = 2 * jnp.pi * u[0], jnp.where(u[1] < 0.5, -1.0, 1.0)
    room = jnp.asarray(params.half_arena, jnp.float32) - jnp.array([AMPLITUDE / 2, AMPLITUDE]) - 0.5
    centre = jnp.clip(pos - _offset(phase), -room, room)
    aux = jnp.zeros(8, jnp.float32).at[:2].set(centre).at[2].set(phase).at[3].set(direction)
    return centre + _offset(phase), _velocity(phase, direction), aux


def step(aux, pos, vel, u, params):
    """Advances the phase by w dt and returns the chord velocity to the eight's next point, so that
    the platform stays on it (the env integrates the position)."""
    centre, direction = aux[:2], aux[3]
    phase = aux[2] + direction * OMEGA * params.dt
    return aux.at[2].set(phase), (centre + _offset(phase) - pos) / params.dt


register_trajectory("figure8", init, step)
