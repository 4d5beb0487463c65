"""Reward (Eq. 3), distance (Eq. 4 corrected) and the landing/crash conditions, on the true state."""

import jax.numpy as jnp

from uavland_jax.env.params import EnvParams


def horizontal_dist(uav_pos, platform_pos):
    """Eq. 4 as meant: sqrt((Xu - Xt)^2 + (Yu - Yt)^2), m."""
    return jnp.sqrt(jnp.sum((uav_pos[..., :2] - platform_pos[..., :2]) ** 2, axis=-1))


def tracking_reward(dist, params: EnvParams):
    """Eq. 3: -10 beyond lost_dist, -0.1 * dist in [land_dist, lost_dist], +10 below land_dist."""
    return jnp.where(dist > params.lost_dist, -10.0, jnp.where(dist < params.land_dist, 10.0, -0.1 * dist))


def landed(height, dist, params: EnvParams):
    """§3.1: height below land_height and horizontal distance below land_dist."""
    return (height < params.land_height) & (dist < params.land_dist)


def crashed(height, dist, params: EnvParams):
    """Down at the ground (z <= 0) without having landed."""
    return (height <= 0.0) & ~landed(height, dist, params)
