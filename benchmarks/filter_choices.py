"""Why the Kalman filter has its process noise, its priors and an estimated sigma: landing with a fixed tracker.

    python benchmarks/filter_choices.py --episodes 1000

A hand-written tracker (command = estimated platform velocity + 2.5 /s x estimated relative
position) flies the hybrid policy's perception (Table 2 on the same estimate, vertical priority
on) for each filter setting, so the filter alone changes. Landing success and crash rate (%) per
trajectory at sigma 0, 1, 2 and 4, on the same episodes for every setting.
"""

import argparse

import jax.numpy as jnp
import numpy as np

from uavland_jax import UAVLanding
from uavland_jax.checks import nonnegative
from uavland_jax.control import HybridStrategy, KalmanConfig, hybrid_controller
from uavland_jax.env import PAPER_TRAJECTORIES
from uavland_jax.evaluation.protocols import Condition, Evaluator

SETTINGS = {
    "default (10 m/s^2, priors, 1.5 x the sigma estimate)": KalmanConfig(),
    "1.0 x the sigma estimate": KalmanConfig(noise_inflation=1.0),
    "2.0 x the sigma estimate": KalmanConfig(noise_inflation=2.0),
    "platform accel 4 m/s^2": KalmanConfig(platform_accel_std=4.0),
    "no priors (start, platform top)": KalmanConfig(known_start=False, platform_top=None),
    # A prior that outweighs every reading: one fixed sigma for all episodes instead of the estimate.
    "sigma fixed at 2 m": KalmanConfig(noise_prior_std=2.0, noise_prior_count=1e12, noise_inflation=1.0),
    "sigma fixed at 4 m": KalmanConfig(noise_prior_std=4.0, noise_prior_count=1e12, noise_inflation=1.0),
}


def tracker(kalman: KalmanConfig, gain: float = 2.5):
    """make(env) -> Controller: the fixed tracker on this filter's estimate."""
    def make(env: UAVLanding):
        policy = HybridStrategy(env.params, kalman=kalman)

        def actor(x):  # actor input: relative position and platform velocity in units of 5 m, 5 m/s
            return jnp.clip((x[..., 6:8] + gain * x[..., 0:2]) * 5.0 / env.params.uav_vxy_max, -1.0, 1.0)

        return hybrid_controller(env, policy, actor)
    return make


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per trajectory and sigma")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.0, 1.0, 2.0, 4.0])
    args = parser.parse_args()
    if args.episodes < 1 or not all(map(nonnegative, args.sigmas)):
        parser.error("--episodes must be positive and every sigma finite and at least 0")
    evaluator = Evaluator({name: tracker(k) for name, k in SETTINGS.items()}, args.episodes)
    print("| filter | sigma | " + " | ".join(f"{t} landed / crashed" for t in PAPER_TRAJECTORIES) + " |")
    print("|---|---:|" + "---:|" * len(PAPER_TRAJECTORIES))
    for name in SETTINGS:
        for sigma in args.sigmas:
            metrics, _ = evaluator.run(name, Condition("landing", sigma))
            cells = evaluator.per_trajectory(metrics)
            row = [f"{100 * np.mean(cells[t]['landed'] > 0):.1f} / {100 * np.mean(cells[t]['crashed'] > 0):.1f}"
                   for t in PAPER_TRAJECTORIES]
            print(f"| {name} | {sigma:g} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
