"""uavland_jax: UAV tracking and landing on a moving platform, in pure JAX."""

import contextlib
import io

from uavland_jax.env import EnvParams, EpisodeParams, UAVLanding, register_trajectory

__version__ = "0.1.0"

with contextlib.redirect_stdout(io.StringIO()):  # mujoco's optional GPU backend prints on import
    from brax import envs as _brax_envs

_brax_envs.register_environment("uav_landing", UAVLanding)

__all__ = ["EnvParams", "EpisodeParams", "UAVLanding", "register_trajectory", "__version__"]
