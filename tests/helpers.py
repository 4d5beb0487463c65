"""Small shared pieces for the tests."""

import jax
import jax.numpy as jnp

from uavland_jax.env import EpisodeParams
from uavland_jax.training.checkpoint import latest_step


def episode(trajectory=0, noise_std=0.0, window_len=0, window_start=1, task=0, wind=(0.0, 0.0), gust_std=0.0,
            gust_tau=1.0):
    return EpisodeParams(jnp.int32(trajectory), jnp.float32(noise_std), jnp.int32(window_len), jnp.int32(window_start),
                         jnp.int32(task), jnp.asarray(wind, jnp.float32), jnp.float32(gust_std), jnp.float32(gust_tau))


def run(env, state, actions):
    """Steps one env through actions (T, action_size); returns the stacked states."""
    def body(s, a):
        s = env.step(s, a)
        return s, s
    return jax.lax.scan(body, state, actions)[1]


def truth(sim):
    """The true 12-value state in Eq. 1 order, written out here rather than taken from the package."""
    return jnp.concatenate([sim.uav_pos, sim.uav_vel, sim.plat_pos, sim.plat_vel], axis=-1)


def newest(run):
    return run / "checkpoints" / str(latest_step(run / "checkpoints"))


def damage(path, how):
    data = path.read_bytes()
    if how == "flip":
        path.write_bytes(data[:len(data) // 2] + bytes([data[len(data) // 2] ^ 0xFF]) + data[len(data) // 2 + 1:])
    elif how == "truncate":
        path.write_bytes(data[:len(data) // 2])
    elif how == "garbage":
        path.write_bytes(b"not a checkpoint" * 4)
    else:
        path.unlink()
