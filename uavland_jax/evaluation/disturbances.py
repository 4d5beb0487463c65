"""Landing under wind and on a less ideal vehicle (eval.py --disturbances).

- `landing_wind`: landing with the intermittent window at each steady wind speed (with the env's
  gusts) and sigma. The wind speeds' episodes are the same episodes (starts, platform motion,
  noise, window, wind heading, the gusts' draws): only the speed differs, so a column's change is
  the wind's.
- `landing_plant`: the same landing on each vehicle of `PLANTS` (no wind): the point mass every
  controller here assumes, and the attitude plant with a command delay, flown without retraining.

results.json: section[controller][trajectory][sigma][wind speed or vehicle] = landing_summary.
"""

from __future__ import annotations

from uavland_jax.env import EnvParams
from uavland_jax.evaluation.cells import Cell, add, cells
from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_summary
from uavland_jax.evaluation.report import SUCCESS, Table, _outcomes

WIND_SPEEDS = (0.0, 2.0, 4.0, 6.0)  # m/s
SIGMAS = (0.0, 2.0)
PLANTS = {  # vehicle label -> EnvParams fields
    "point mass": dict(plant="point_mass", command_delay=0),
    "attitude, 1-step delay": dict(plant="attitude", command_delay=1),
}


def evaluate_disturbances(controllers: dict, env_params: EnvParams, episodes: int, seed: int, trajectories,
                          window_len: int) -> dict:
    """The two sections, for `controllers` (name -> make(env) -> Controller) on `env_params`'s vehicle."""
    results = {"landing_wind": {}, "landing_plant": {},
               "disturbances_meta": dict(wind_speeds=list(WIND_SPEEDS), sigmas=list(SIGMAS), window_len=window_len,
                                         gust_intensity=env_params.gust_intensity, gust_length=env_params.gust_length,
                                         drag_coeff=env_params.drag_coeff, vehicle=_vehicle(env_params),
                                         plants={label: _vehicle(env_params.replace(**fields))
                                                 for label, fields in PLANTS.items()})}
    windy = Evaluator(controllers, episodes, seed, trajectories, env_params, windy=True)
    for name in controllers:
        for sigma in SIGMAS:
            for speed in WIND_SPEEDS:
                _store(results, "landing_wind", windy, name, Condition("landing", sigma, window_len, speed), str(speed))
    for label, fields in PLANTS.items():
        vehicle = Evaluator(controllers, episodes, seed, trajectories, env_params.replace(**fields))
        for name in controllers:
            for sigma in SIGMAS:
                _store(results, "landing_plant", vehicle, name, Condition("landing", sigma, window_len), label)
    return results


def _store(results: dict, section: str, evaluator: Evaluator, name: str, condition: Condition, column: str) -> None:
    metrics, _ = evaluator.run(name, condition)
    for trajectory, m in evaluator.per_trajectory(metrics).items():
        add(results, Cell(section, name, trajectory, condition.sigma, column, landing_summary(m)))


def _vehicle(p: EnvParams) -> dict:
    fields = ("plant", "tau", "accel_max", "command_delay")
    fields += ("attitude_tau", "tilt_max_deg", "thrust_max_g") if p.plant == "attitude" else ()
    return {f: getattr(p, f) for f in fields}


def disturbance_tables(results: dict) -> list[Table]:
    window = results["disturbances_meta"]["window_len"]
    meta = results["disturbances_meta"]
    return [
        _table(results, "landing_wind", [f"wind {float(w):g} m/s" for w in meta["wind_speeds"]],
               f"Beyond the paper: landing under steady wind with gusts (std {meta['gust_intensity']:g} x the speed, "
               f"correlation time {meta['gust_length']:g} m / the speed), window L = {window}: "
               f"{SUCCESS} / crashes / timeouts"),
        _table(results, "landing_plant", list(meta["plants"]),
               f"Beyond the paper: landing on another vehicle, no retraining, window L = {window}: "
               f"{SUCCESS} / crashes / timeouts"),
    ]


def _table(results: dict, name: str, columns: list, title: str) -> Table:
    """One row per (trajectory, controller, sigma), one column per wind speed or vehicle."""
    rows, episodes = {}, {}
    for cell in cells(results, name):
        key = (cell.controller, cell.trajectory, cell.sigma)
        rows.setdefault(key, [cell.trajectory, cell.controller, f"{cell.sigma:g}"]).append(_outcomes(cell.summary))
        episodes.setdefault(key, cell.summary["episodes"])
    rows = [row + [episodes[key]] for key, row in rows.items()]
    return Table(name, title, ["trajectory", "controller", "sigma"] + columns + ["episodes"], rows)
