"""Landing on each vehicle (eval.py --vehicles): the point mass every controller here assumes, the
attitude plant with a command delay, and crazyflow's identified drones (the crazyflow extra), all
flown without retraining, at sigma 0 and 2, with the intermittent window and without.

The vehicles' episodes are the same episodes (starts, platform motion, noise, window): only the
vehicle differs, so a column's change is the vehicle's. A Crazyflie cannot fly the paper's task
(5 m/s platforms from 5 m): its scaled column flies the task scaled by CRAZYFLIE_SCALE
(env/scaling.py), every controller through control/scaled.py, its episodes the others' scaled
(the row's sigma is in the paper's units, times the scale on it). results.json:
vehicles[controller][trajectory][sigma][vehicle] (window on) and vehicles_no_window, each a
landing_summary.
"""

from __future__ import annotations

from uavland_jax.env import PAPER_TRAJECTORIES, EnvParams
from uavland_jax.env.scaling import CRAZYFLIE_SCALE
from uavland_jax.env.vehicles import DRONES, require_available
from uavland_jax.evaluation.cells import Cell, add, cells
from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_summary
from uavland_jax.evaluation.report import SUCCESS, Table, _outcomes

SIGMAS = (0.0, 2.0)
PLANTS = {  # vehicle label -> EnvParams fields: our own plants
    "point mass": dict(plant="point_mass", command_delay=0, vehicle_spread=0.0),
    "attitude, 1-step delay": dict(plant="attitude", command_delay=1, vehicle_spread=0.0),
}
# crazyflow's nominal drones (the extra): the X500 and a Crazyflie on the paper's task, the Crazyflie on the
# task scaled for it (vehicle label -> the task's scale)
SCALED = {f"cf2x_L250, scaled {CRAZYFLIE_SCALE:g}": CRAZYFLIE_SCALE}
DRONE_LABELS = {"hb_x500": "hb_x500", "cf2x_L250": "cf2x_L250"} | {label: "cf2x_L250" for label in SCALED}
VEHICLES = PLANTS | {label: dict(plant=drone, command_delay=0, vehicle_spread=0.0)
                     for label, drone in DRONE_LABELS.items()}
SECTIONS = ("vehicles", "vehicles_no_window")


def evaluate_vehicles(controllers: dict, env_params: EnvParams, episodes: int, seed: int, trajectories,
                      window_len: int, ground_effect: bool = False) -> dict:
    """Both sections for `controllers` (name -> make(env) -> Controller), every vehicle of VEHICLES
    (its drones with the ground effect if asked)."""
    require_vehicles()
    results = {section: {} for section in SECTIONS}
    results["vehicles_meta"] = dict(sigmas=list(SIGMAS), window_len=window_len,
                                    vehicles={label: vehicle_fields(vehicle_params(label, env_params, ground_effect))
                                              | ({"scale": SCALED[label]} if label in SCALED else {})
                                              for label in VEHICLES})
    for label in VEHICLES:
        vehicle = vehicle_evaluator(label, controllers, env_params, episodes, seed, trajectories, ground_effect)
        for name in controllers:
            for sigma in SIGMAS:
                for section, window in (("vehicles", window_len), ("vehicles_no_window", 0)):
                    store(results, section, vehicle, name, Condition("landing", sigma, window), label)
    return results


def vehicle_evaluator(label: str, controllers: dict, env_params: EnvParams, episodes: int, seed: int = 0,
                      trajectories=PAPER_TRAJECTORIES, ground_effect: bool = False) -> Evaluator:
    """An Evaluator of VEHICLES[label] for `controllers`, on its task's scale; `ground_effect` for a
    crazyflow drone's label."""
    return Evaluator(controllers, episodes, seed, trajectories, vehicle_params(label, env_params, ground_effect),
                     scale=SCALED.get(label, 1.0))


def vehicle_params(label: str, env_params: EnvParams, ground_effect: bool = False) -> EnvParams:
    """`env_params` flying VEHICLES[label] (at the paper's scale), a drone with the ground effect if asked."""
    return flying(VEHICLES[label], env_params, ground_effect)


def paper_vehicle(env_params: EnvParams) -> EnvParams:
    """`env_params` flying the paper's vehicle, the point mass with no command delay: the paper's tables' for
    any policy, whatever vehicles it trained on (eval.py --vehicles flies the others)."""
    return flying(VEHICLES["point mass"], env_params)


def flying(fields: dict, env_params: EnvParams, ground_effect: bool = False) -> EnvParams:
    """`env_params` flying the vehicle of these EnvParams fields, a drone with the ground effect if asked."""
    fields = fields | ({"ground_effect": True} if ground_effect and fields["plant"] in DRONES else {})
    return env_params.replace(**fields)


def require_vehicles() -> None:
    """ValueError (one line) unless every vehicle of VEHICLES can fly here: before any work."""
    for fields in VEHICLES.values():
        if fields["plant"] in DRONES:
            require_available(fields["plant"])


def store(results: dict, section: str, evaluator: Evaluator, name: str, condition: Condition, column: str) -> None:
    """One condition's landing, per trajectory, as cells of `section` in column `column`."""
    metrics, _ = evaluator.run(name, condition)
    for trajectory, m in evaluator.per_trajectory(metrics).items():
        add(results, Cell(section, name, trajectory, condition.sigma, column, landing_summary(m)))


def vehicle_fields(p: EnvParams) -> dict:
    """The EnvParams fields that define `p`'s vehicles (a mix's plant and delay as tuples, else one value)."""
    fields = ("plant", "command_delay")
    fields += ("tau", "accel_max") if len(p.drones) < len(p.plant) else ()
    fields += ("attitude_tau", "tilt_max_deg", "thrust_max_g") if "attitude" in p.plant else ()
    drone = ("dynamics_hz", "setpoint_leash", "crash_tilt_deg", "vehicle_spread", "ground_effect")
    fields += drone if p.crazyflow else ()
    values = {f: getattr(p, f) for f in fields}
    return values | {f: values[f][0] for f in ("plant", "command_delay") if len(values[f]) == 1}


def vehicle_tables(results: dict) -> list[Table]:
    meta = results["vehicles_meta"]
    window = {"vehicles": f"window on (L = {meta['window_len']})", "vehicles_no_window": "no window"}
    return [columns_table(results, section, list(meta["vehicles"]),
                          f"Beyond the paper: landing on each vehicle, no retraining, {window[section]}: "
                          f"{SUCCESS} / crashes / timeouts")
            for section in SECTIONS]


def columns_table(results: dict, name: str, columns: list, title: str, cell_text=_outcomes,
                  sigma: bool = True) -> Table:
    """One row per (trajectory, controller, sigma), one column per `columns` (a wind speed, a vehicle, a
    sensor setting), each cell `cell_text(summary)`; without `sigma`, no sigma column (one sigma)."""
    rows, episodes = {}, {}
    for cell in cells(results, name):
        key = (cell.controller, cell.trajectory, cell.sigma)
        first = [cell.trajectory, cell.controller] + ([f"{cell.sigma:g}"] if sigma else [])
        rows.setdefault(key, first).append(cell_text(cell.summary))
        episodes.setdefault(key, cell.summary["episodes"])
    rows = [row + [episodes[key]] for key, row in rows.items()]
    header = ["trajectory", "controller"] + (["sigma"] if sigma else []) + columns + ["episodes"]
    return Table(name, title, header, rows)
