"""Which part of the sensors per source costs the landings (docs/sensing.md): a policy (the shipped
pretrained/ddpg, or a run's), pid and the filtered PID at the tables' sigma 0, from the paper's
sensor through GPS alone to exact GPS with ever narrower cameras; the same tables as eval.py
--sensing (success / crash / timeout, the camera's in-view share), on this ladder of settings.

    python benchmarks/sensing.py                        # 200 episodes a cell
    python benchmarks/sensing.py --checkpoint runs/mine --episodes 1000
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from uavland_jax.control import pid_controller
from uavland_jax.deploy.export import exported_policy
from uavland_jax.env import PAPER_TRAJECTORIES
from uavland_jax.evaluation.cells import POLICY
from uavland_jax.evaluation.sensing import NOMINAL, PAPER, evaluate_sensing, sensing_controllers, sensing_tables
from uavland_jax.training import CheckpointError, load_policy

PRETRAINED = Path(__file__).resolve().parents[1] / "pretrained" / "ddpg"
EXACT_GPS = dict(own_pos_std=0.0, own_vel_std=0.0)
GPS = {k: NOMINAL[k] for k in ("own_pos_std", "own_vel_std")}
LADDER = {  # label -> (EnvParams fields, wind speed)
    "the paper's sensor": (PAPER, 0.0),
    "GPS, no camera": (PAPER | GPS, 0.0),
    "exact GPS, camera 170 deg": (PAPER | EXACT_GPS | dict(camera_fov_deg=170.0), 0.0),
    "exact GPS, camera 90 deg": (PAPER | EXACT_GPS | dict(camera_fov_deg=90.0), 0.0),
    "exact GPS, camera 60 deg": (PAPER | EXACT_GPS | dict(camera_fov_deg=60.0), 0.0),
    "GPS, camera 60 deg (nominal)": (NOMINAL, 0.0),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, help="a run to fly (default: the shipped pretrained/ddpg)")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per trajectory and setting")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error("--episodes must be positive")
    try:
        saved = load_policy(args.checkpoint) if args.checkpoint else exported_policy(PRETRAINED)
    except (ValueError, CheckpointError) as error:
        raise SystemExit(f"error: {error}") from None
    start = time.perf_counter()
    controllers = sensing_controllers({POLICY: saved.controller}, {"pid": pid_controller})
    results = evaluate_sensing(controllers, saved.env_params, args.episodes, 0,
                               PAPER_TRAJECTORIES, LADDER)
    print(f"{args.checkpoint or PRETRAINED}, {args.episodes} episodes a cell, sigma 0, window off "
          f"(GPS: {GPS['own_pos_std']:g} m, {GPS['own_vel_std']:g} m/s)\n")
    for table in sensing_tables(results):
        print(table.markdown() + "\n")
    print(f"{time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
