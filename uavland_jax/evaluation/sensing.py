"""Landing and tracking under the sensors per source (eval.py --sensing; docs/sensing.md): around a
nominal suite (GPS 1 m and 0.1 m/s, a 60-degree camera with 1 px of error), one setting changed at
a time: a 90-degree camera, a worse GPS, more pixel noise, 4 m/s wind with gusts; the paper's
sensor beside, for scale. The tables' sigma no longer reaches a source with a sensor of its own,
so every cell is at sigma 0, window off: what is left is the sensors'.

Every controller flies as it is (a policy with the filter it was trained with); the filtered PID
judges each source's hold apart, as a filter built for this sensor suite would. results.json:
sensing[controller][trajectory][0.0][setting] (landing) and sensing_tracking (tracking), each a
summary with the camera's in-view share (%) where there is a camera; sensing_meta: each setting's
fields.
"""

from __future__ import annotations

import functools

from uavland_jax.control import pid_kf_controller
from uavland_jax.control.kalman import KalmanConfig
from uavland_jax.env import EnvParams
from uavland_jax.evaluation.cells import Cell, add, cells
from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_summary, tracking_summary
from uavland_jax.evaluation.report import SUCCESS, Table, _outcomes

# Every sensor field set, so that a run trained with sensors of its own is flown on these alone.
PAPER = dict(own_pos_std=None, own_vel_std=None, camera_fov_deg=None)
NOMINAL = dict(own_pos_std=1.0, own_vel_std=0.1, camera_fov_deg=60.0,
               camera_range=EnvParams.camera_range, camera_angle_std=0.003)
SETTINGS = {  # label -> (EnvParams fields, wind speed m/s)
    "the paper's sensor": (PAPER, 0.0),
    "nominal": (NOMINAL, 0.0),
    "camera 90 deg": (NOMINAL | dict(camera_fov_deg=90.0), 0.0),
    "GPS 2.5 m, 0.3 m/s": (NOMINAL | dict(own_pos_std=2.5, own_vel_std=0.3), 0.0),
    "pixel error 0.01 rad": (NOMINAL | dict(camera_angle_std=0.01), 0.0),
    "wind 4 m/s": (NOMINAL, 4.0),
}
SECTIONS = {"sensing": ("landing", landing_summary), "sensing_tracking": ("tracking", tracking_summary)}


def sensing_controllers(controllers: dict, pids: dict) -> dict:
    """The policy and pid as given; pid-kf judging each source's hold apart."""
    return controllers | {"pid": pids["pid"],
                          "pid-kf": functools.partial(pid_kf_controller, kalman=KalmanConfig(hold_per_source=True))}


def evaluate_sensing(controllers: dict, env_params: EnvParams, episodes: int, seed: int, trajectories,
                     settings: dict = SETTINGS) -> dict:
    """Both sections for `controllers` (name -> make(env) -> Controller), every setting of `settings`
    (label -> (EnvParams fields, wind speed))."""
    results = {section: {} for section in SECTIONS}
    results["sensing_meta"] = {label: dict(fields, wind_speed=wind) for label, (fields, wind) in settings.items()}
    for label, (fields, wind) in settings.items():
        evaluator = Evaluator(controllers, episodes, seed, trajectories, env_params.replace(**fields),
                              windy=wind > 0)
        for name in controllers:
            for section, (task, summary) in SECTIONS.items():
                metrics, _ = evaluator.run(name, Condition(task, 0.0, 0, wind))
                for trajectory, m in evaluator.per_trajectory(metrics).items():
                    add(results, Cell(section, name, trajectory, 0.0, label, summary(m)))
    return results


def sensing_tables(results: dict) -> list[Table]:
    labels = list(results["sensing_meta"])
    return [_table(results, "sensing", labels, lambda s: _outcomes(s) + _seen(s),
                   f"Beyond the paper: landing under each sensor suite (docs/sensing.md), {SUCCESS} / crashes / "
                   "timeouts [the camera's in-view share of the steps]"),
            _table(results, "sensing_tracking", labels, lambda s: f"{s['tsr']:.1f}" + _seen(s),
                   "Beyond the paper: tracking TSR (%) under each sensor suite [the camera's in-view share]")]


def _seen(summary: dict) -> str:
    return f" [{summary['in_view']:.0f}]" if "in_view" in summary else ""


def _table(results: dict, section: str, columns: list, cell_text, title: str) -> Table:
    """One row per (trajectory, controller), one column per sensor setting."""
    rows, episodes = {}, {}
    for cell in cells(results, section):
        key = (cell.controller, cell.trajectory)
        rows.setdefault(key, [cell.trajectory, cell.controller]).append(cell_text(cell.summary))
        episodes.setdefault(key, cell.summary["episodes"])
    return Table(section, title, ["trajectory", "controller"] + columns + ["episodes"],
                 [row + [episodes[key]] for key, row in rows.items()])
