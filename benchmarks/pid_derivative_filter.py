"""Why the PID's derivative is filtered over 2 s: the UAV's acceleration while tracking at sigma 0.

    python benchmarks/pid_derivative_filter.py --episodes 500

For each trajectory and derivative filter time constant: the mean |ax| (m/s^2) of the UAV over
the last 15 s of 500 tracking episodes, and the tracking RMSE x. A ringing velocity loop shows as
a mean |ax| of several m/s^2 on the smooth trajectories.
"""

import argparse

import jax
import numpy as np

from uavland_jax import UAVLanding
from uavland_jax.control import pid_controller
from uavland_jax.env import PAPER_TRAJECTORIES
from uavland_jax.evaluation.metrics import episode_metrics
from uavland_jax.rollout import record_everything, rollout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--taus", type=float, nargs="+", default=[0.2, 0.5, 1.0, 2.0])
    args = parser.parse_args()
    if args.episodes < 1 or min(args.taus) <= 0:
        parser.error("--episodes and --taus must be positive")
    print("| trajectory | derivative filter (s) | mean abs ax (m/s^2) | RMSE x (m) |\n|---|---:|---:|---:|")
    for trajectory in PAPER_TRAJECTORIES:
        env = UAVLanding(task="tracking", trajectory=trajectory)
        for tau in args.taus:
            controller = pid_controller(env, derivative_tau=tau)
            records = jax.jit(lambda k: rollout(env, controller, k, args.episodes, 600, None, record_everything))(
                jax.random.key(0))
            accel = np.abs(np.diff(np.asarray(records["uav_vel"])[300:, :, 0], axis=0)).mean() / env.params.dt
            rmse = float(episode_metrics(records)["rmse_x"].mean())
            print(f"| {trajectory} | {tau:g} | {accel:.2f} | {rmse:.2f} |")


if __name__ == "__main__":
    main()
