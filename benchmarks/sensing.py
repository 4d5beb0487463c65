"""Which part of the sensors per source costs the landings (docs/sensing.md): a policy (the shipped
pretrained/ddpg or another exported controller, or a run's), pid and the filtered PID at the tables'
sigma 0, from the paper's sensor through GPS alone to exact GPS with ever narrower cameras; the same tables as eval.py
--sensing (success / crash / timeout, the camera's in-view share), on this ladder of settings.
With --ablation, which part of the camera's strategy wins them back: the policy's actor flown with
one more piece of it a row, on the nominal suite, calm and in 4 m/s wind; and where the whole
strategy still misses: its calm landings split by whether the env turned the platform at the
arena's wall or clipped its speed during the episode.

    python benchmarks/sensing.py                        # 200 episodes a cell
    python benchmarks/sensing.py --checkpoint runs/mine --episodes 1000
    python benchmarks/sensing.py --ablation --episodes 1000
    python benchmarks/sensing.py --ablation --policy-file pretrained/ddpg-vehicles --episodes 1000
    python benchmarks/sensing.py --ablation --policy-file pretrained/ddpg-vehicles --vehicle hb_x500
    python benchmarks/sensing.py --ablation --camera-pad-radius 0.8 --episodes 1000

`--vehicle` flies another vehicle of eval.py --vehicles' (crazyflow's X500 with the crazyflow extra), the
same episodes and sensors; `--camera-pad-radius` has every camera see the platform by a marker board over
its deck (EnvParams.camera_pad_radius) instead of its centre alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from uavland_jax.checks import nonnegative
from uavland_jax.control import pid_controller
from uavland_jax.control.hybrid import CAMERA_STRATEGY, camera_strategy
from uavland_jax.control.kalman import with_accelerometer
from uavland_jax.deploy.export import exported_policy
from uavland_jax.env import PAPER_TRAJECTORIES
from uavland_jax.evaluation.cells import POLICY
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.evaluation.sensing import (
    NOMINAL,
    PAPER,
    SETTINGS,
    evaluate_sensing,
    sensing_controllers,
    sensing_tables,
)
from uavland_jax.evaluation.vehicles import SCALED, VEHICLES, vehicle_params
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


ABLATION_SETTINGS = {label: SETTINGS[label] for label in ("nominal", "wind 4 m/s")}


def strategy_ladder(saved) -> dict:
    """The policy `saved`'s actor with the camera's strategy built up one piece a row (make(env) -> Controller), every
    row with the strategy's low-pass in a landing."""
    held_apart = with_accelerometer(dataclasses.replace(saved.hybrid.kalman, hold_per_source=True))
    relative = camera_strategy(held_apart)
    fly = lambda **pieces: saved.flown_with(landing_smoothing=CAMERA_STRATEGY["landing_smoothing"], **pieces)  # noqa: E731
    return {"Table 2; holds per source, the accelerometer": fly(kalman=held_apart),
            "+ the relative filter": fly(kalman=relative),
            "+ the camera's vertical": fly(kalman=relative, vertical=CAMERA_STRATEGY["vertical"]),
            "+ the centring gain: the camera's strategy": saved.flown_with(kalman=relative, **CAMERA_STRATEGY)}


def with_board(settings: dict, radius: float) -> dict:
    """`settings` (label -> (EnvParams fields, wind speed)) with every camera seeing the deck's board of `radius` m."""
    return {label: (fields | dict(camera_pad_radius=radius) if fields.get("camera_fov_deg") else fields, wind)
            for label, (fields, wind) in settings.items()}


def clipped_split(make, env_params, episodes: int, radius: float = 0.0) -> str:
    """The controller `make`'s landings on the nominal suite (every camera seeing a board of `radius` m) in calm
    air, split by whether the env changed the platform's motion (turned it at the arena's wall, or clipped its
    speed to platform_v_max)."""
    nominal = env_params.replace(**NOMINAL, camera_pad_radius=radius)
    evaluator = Evaluator({"camera": make}, episodes, 0, env_params=nominal)
    metrics, _ = evaluator.run("camera", Condition("landing", 0.0))
    lines = ["| trajectory | landed (%) | episodes whose platform the env turned or clipped (%) | landed among them "
             "(%) | landed among the others (%) |", "|---|---:|---:|---:|---:|"]
    for name, m in evaluator.per_trajectory(metrics).items():
        landed, changed = m["landed"] > 0, m["platform_clipped_steps"] > 0
        share = lambda mask: f"{100 * landed[mask].mean():.1f}" if mask.any() else "-"  # noqa: E731
        lines.append(f"| {name} | {100 * landed.mean():.1f} | {100 * changed.mean():.1f} | {share(changed)} | "
                     f"{share(~changed)} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", type=Path, help="a run to fly (default: --policy-file's)")
    parser.add_argument("--policy-file", type=Path, default=PRETRAINED, help="an exported controller to fly")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per trajectory and setting")
    parser.add_argument("--ablation", action="store_true", help="the camera's strategy built up a piece at a time")
    parser.add_argument("--vehicle", default="point mass", choices=[v for v in VEHICLES if v not in SCALED],
                        help="the vehicle every controller flies (default: the point mass)")
    parser.add_argument("--camera-pad-radius", type=float, default=0.0,
                        help="every camera sees the platform by a marker board of this radius over its deck (m)")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error("--episodes must be positive")
    if not nonnegative(args.camera_pad_radius):
        parser.error(f"--camera-pad-radius must be finite and >= 0, got {args.camera_pad_radius}")
    try:
        saved = load_policy(args.checkpoint) if args.checkpoint else exported_policy(args.policy_file)
        env_params = vehicle_params(args.vehicle, saved.env_params)  # a drone without crazyflow: its one line
    except (ValueError, CheckpointError) as error:
        raise SystemExit(f"error: {error}") from None
    start = time.perf_counter()
    if args.ablation:
        controllers, settings = strategy_ladder(saved), ABLATION_SETTINGS
    else:
        controllers, settings = sensing_controllers({POLICY: saved.controller}, {"pid": pid_controller}), LADDER
    settings = with_board(settings, args.camera_pad_radius)
    results = evaluate_sensing(controllers, env_params, args.episodes, 0, PAPER_TRAJECTORIES, settings)
    board = f", the deck's board {args.camera_pad_radius:g} m" if args.camera_pad_radius else ""
    print(f"{args.checkpoint or args.policy_file} on the {args.vehicle}, {args.episodes} episodes a cell, sigma 0, "
          f"window off (GPS: {GPS['own_pos_std']:g} m, {GPS['own_vel_std']:g} m/s{board})\n")
    for table in sensing_tables(results):
        print(table.markdown() + "\n")
    if args.ablation:
        print(clipped_split(list(controllers.values())[-1], env_params, args.episodes, args.camera_pad_radius) + "\n")
    print(f"{time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
