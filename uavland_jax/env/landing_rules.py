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


def holding_vz(height, dist, params: EnvParams):
    """Table 2 (our frame, m/s) for sensors that read alike at any height (the paper's): the altitude held
    where Table 2 climbs (beyond 4 m, and §4.1's climb back when lost), which widens a camera's view and
    here only costs the descent's time; and at or below land_height the descent goes on over the pad and
    waits beside it, where Table 2 hovers over the pad at the threshold (the estimate's few millimetres
    decide the landing) and descends beside it into the ground."""
    vz = jnp.minimum(landing_vz(height, dist, params), 0.0)
    over = dist < params.land_dist
    return jnp.where(height <= params.land_height, jnp.where(over, -0.5 * height, 0.0), vz)


# The "camera" vertical's design (a controller is never told the camera's field of view): it descends
# while the platform lies within CENTRED times the height (a 44-degree cone, inside a 60-degree camera's
# 0.58) and was seen within SEEN_STEPS; unseen longer, it climbs at its climb limit up to CEILING times
# the start altitude (a camera's view widens with height). Below COMMIT_HEIGHT, within land_dist and
# seen within COMMIT_SEEN_STEPS (the descent's second), it commits: down at COMMIT_SPEED to contact, the
# horizontal command the estimated platform velocity plus COMMIT_GAIN times the estimated offset.
CENTRED = 0.4
SEEN_STEPS = 5
CEILING = 2.0
COMMIT_HEIGHT = 1.6  # m
COMMIT_SPEED = 2.5  # m/s
COMMIT_SEEN_STEPS = 20
COMMIT_GAIN = 2.0  # 1/s


def camera_commit(height, dist, unseen, params: EnvParams):
    """Whether the "camera" vertical commits to the final descent (`unseen`: steps since the platform
    was last seen)."""
    return (height < COMMIT_HEIGHT) & (dist < params.land_dist) & (unseen <= COMMIT_SEEN_STEPS)


def camera_vz(height, dist, unseen, params: EnvParams):
    """Table 2 (our frame, m/s) for a downward camera, whose view narrows as the UAV descends: its
    descent only while the platform is centred and seen, the altitude held while it is seen
    off-centre, a climb while it is lost, and a committed final descent (camera_commit), which a view
    narrower near the ground than the offset a landing allows would otherwise end blind and slow."""
    low, high = params.vz_up_limits
    centred = dist < CENTRED * height
    searching = jnp.where(height < CEILING * params.start_altitude, high, 0.0)
    vz = jnp.where(unseen <= SEEN_STEPS, jnp.where(centred, landing_vz(height, dist, params), 0.0), searching)
    return jnp.clip(jnp.where(camera_commit(height, dist, unseen, params), -COMMIT_SPEED, vz), low, high)
