import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax.env import EnvParams
from uavland_jax.env.reward import crashed, horizontal_dist, landed, tracking_reward

P = EnvParams()


@pytest.mark.parametrize(
    "dist, expected",
    [
        (0.0, 10.0), (0.7999, 10.0),  # dist < 0.8
        (0.8, -0.08), (3.0, -0.3), (6.0, -0.6),  # 0.8 <= dist <= 6, both ends included
        (6.0001, -10.0), (50.0, -10.0),  # dist > 6
    ],
)
def test_eq3_branches_and_boundaries(dist, expected):
    assert float(tracking_reward(jnp.float32(dist), P)) == pytest.approx(expected, rel=1e-5)


def test_dist_is_horizontal_eq4_corrected():
    uav = jnp.array([3.0, 4.0, 5.0])
    platform = jnp.array([0.0, 0.0, 0.0])
    assert float(horizontal_dist(uav, platform)) == pytest.approx(5.0)
    # Eq. 4 as printed would use (Xu - Yt) twice; the corrected one separates the axes.
    assert float(horizontal_dist(jnp.array([1.0, 0.0, 9.0]), jnp.array([0.0, 1.0, 0.0]))) == pytest.approx(np.sqrt(2))


@pytest.mark.parametrize(
    "height, dist, is_landed, is_crash",
    [
        (0.05, 0.5, True, False), (0.0, 0.5, True, False),
        (0.1, 0.5, False, False),  # height must be strictly below 0.1
        (0.05, 0.8, False, False),  # dist must be strictly below 0.8
        (0.0, 0.9, False, True),  # on the ground off the platform
        (1.0, 0.1, False, False),
    ],
)
def test_landing_and_crash_conditions(height, dist, is_landed, is_crash):
    h, d = jnp.float32(height), jnp.float32(dist)
    assert bool(landed(h, d, P)) is is_landed
    assert bool(crashed(h, d, P)) is is_crash
