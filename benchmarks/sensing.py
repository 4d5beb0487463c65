"""Landing under the sensors per source (docs/sensing.md): a policy (the shipped pretrained/ddpg,
or a run's) and the filtered PID, at the tables' sigma 0, on each sensing setting; success /
crash / timeout (%) per trajectory, and how often the camera saw the platform.

    python benchmarks/sensing.py                        # 200 episodes a cell
    python benchmarks/sensing.py --checkpoint runs/mine --episodes 1000
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from uavland_jax.control import pid_kf_controller
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.deploy.export import exported_policy
from uavland_jax.env import EnvParams
from uavland_jax.evaluation import Condition, Evaluator
from uavland_jax.evaluation.protocols import landing_summary
from uavland_jax.training import CheckpointError, load_policy

PRETRAINED = Path(__file__).resolve().parents[1] / "pretrained" / "ddpg"
GPS = dict(own_pos_std=1.0, own_vel_std=0.1)  # the issue's own-state figures (a u-blox M8: 2.5 m CEP, 0.05 m/s)
EXACT_GPS = dict(own_pos_std=0.0, own_vel_std=0.0)
SETTINGS = {  # name -> EnvParams fields
    "the paper's sensor": {},
    "GPS 1 m, 0.1 m/s, no camera": GPS,
    "exact GPS, camera 170 deg": dict(EXACT_GPS, camera_fov_deg=170.0),
    "exact GPS, camera 90 deg": dict(EXACT_GPS, camera_fov_deg=90.0),
    "exact GPS, camera 60 deg": dict(EXACT_GPS, camera_fov_deg=60.0),
    "GPS 1 m, 0.1 m/s, camera 60 deg": dict(GPS, camera_fov_deg=60.0),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, help="a run to fly (default: the shipped pretrained/ddpg)")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per trajectory and setting")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error("--episodes must be positive")
    try:
        policy = load_policy(args.checkpoint) if args.checkpoint else exported_policy(PRETRAINED)
    except (ValueError, CheckpointError) as error:
        raise SystemExit(f"error: {error}") from None
    controllers = {"policy": policy.controller,  # its filter as trained: it judges the 12 readings held as one
                   "pid-kf, holds per source": functools.partial(pid_kf_controller,
                                                                 kalman=KalmanConfig(hold_per_source=True))}
    print(f"landing at sigma 0, {args.episodes} episodes a trajectory: success / crash / timeout (%) "
          "[the share of steps the camera saw the platform]")
    for setting, fields in SETTINGS.items():
        evaluator = Evaluator(controllers, args.episodes, env_params=EnvParams(**fields))
        for name in controllers:
            metrics, _ = evaluator.run(name, Condition("landing", 0.0))
            cells = []
            for trajectory, m in evaluator.per_trajectory(metrics).items():
                s = landing_summary(m)
                seen = f" [{s['in_view']:.0f}]" if "in_view" in s else ""
                cells.append(f"{trajectory} {s['success_rate']:.0f} / {s['crash_rate']:.0f} / "
                             f"{s['timeout_rate']:.0f}{seen}")
            print(f"{setting:34s} {name:26s} " + ", ".join(cells), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
