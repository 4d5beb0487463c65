"""uavland_jax: UAV tracking and landing on a moving platform, in pure JAX."""

import contextlib
import importlib.util
import io
import os
import sys

# crazyflow's vehicles (the crazyflow extra) call SciPy's rotations on JAX arrays, which needs SciPy's
# array API, switched on before SciPy first loads; uavland_jax's own imports load it (through Brax).
if "scipy" not in sys.modules and importlib.util.find_spec("crazyflow") is not None:
    os.environ.setdefault("SCIPY_ARRAY_API", "1")

from uavland_jax.env import EnvParams, EpisodeParams, UAVLanding, register_trajectory  # noqa: E402

__version__ = "0.1.0"

with contextlib.redirect_stdout(io.StringIO()):  # mujoco's optional GPU backend prints on import
    from brax import envs as _brax_envs

_brax_envs.register_environment("uav_landing", UAVLanding)

__all__ = ["EnvParams", "EpisodeParams", "UAVLanding", "register_trajectory", "__version__"]
