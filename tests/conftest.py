import jax
import pytest

import uavland_jax  # noqa: F401  (registers "uav_landing" with Brax)


@pytest.fixture
def key():
    return jax.random.key(0)
