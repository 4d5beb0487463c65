"""Table 2's heuristic landing rules: vertical speed from height and horizontal distance.

They read only what the sensors give (observed or estimated height and distance), never the true
state. Table 2 is in the paper's sign (positive = descend); `landing_vz` returns our frame.
"""

import jax.numpy as jnp

from uavland_jax.env.params import EnvParams, paper_vz_to_up


def table2_vz_paper(height, dist, params: EnvParams):
    """Table 2 verbatim, paper sign (m/s, positive = descend)."""
    descend = 0.5 * height
    low = height <= params.land_height
    high = height > 3.5
    near = dist < params.land_dist
    far = dist > 4.0
    vz = jnp.where(far, jnp.where(high, 0.0, -1.0), descend)
    return jnp.where(low & near, 0.0, vz)


def climb_back_vz(height, params: EnvParams):
    """§4.1: a UAV that has lost the target returns gradually toward the start altitude (m/s)."""
    return jnp.clip(params.start_altitude - height, -1.0, 1.0)


def landing_vz(height, dist, params: EnvParams):
    """Table 2 in our frame (m/s, positive = climb), plus §4.1's rule that a UAV that has lost
    the target (dist > lost_dist) returns gradually toward the start altitude."""
    vz = paper_vz_to_up(table2_vz_paper(height, dist, params))
    vz = jnp.where(dist > params.lost_dist, climb_back_vz(height, params), vz)
    low, high = params.vz_up_limits
    return jnp.clip(vz, low, high)
