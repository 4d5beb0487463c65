"""The simulator: parameters, dynamics, trajectories, sensors, reward, landing rules, the Env."""

from uavland_jax.env.params import EnvParams, paper_vz_to_up
from uavland_jax.env.trajectories import PAPER_TRAJECTORIES, register_trajectory, registered_trajectories
from uavland_jax.env.uav_landing import EpisodeParams, SimState, UAVLanding, observed_height_dist

__all__ = [
    "PAPER_TRAJECTORIES", "EnvParams", "EpisodeParams", "SimState", "UAVLanding", "observed_height_dist",
    "paper_vz_to_up",
    "register_trajectory", "registered_trajectories",
]
