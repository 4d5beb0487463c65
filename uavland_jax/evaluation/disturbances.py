"""Landing under wind and on a less ideal vehicle (eval.py --disturbances).

- `landing_wind`: landing with the intermittent window at each steady wind speed (with the env's
  gusts) and sigma. The wind speeds' episodes are the same episodes (starts, platform motion,
  noise, window, wind heading, the gusts' draws): only the speed differs, so a column's change is
  the wind's.
- `landing_plant`: the same landing on each vehicle of `PLANTS` (no wind): the point mass every
  controller here assumes, and the attitude plant with a command delay, flown without retraining.

Both envs carry the accelerometer of sensing.ACCELEROMETER, for the controllers whose filter reads it
(sensing.accelerometer_controllers); the others read the same 12 values as without it.

results.json: section[controller][trajectory][sigma][wind speed or vehicle] = landing_summary.
"""

from __future__ import annotations

from uavland_jax.env import EnvParams
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.evaluation.report import SUCCESS, Table
from uavland_jax.evaluation.sensing import ACCELEROMETER
from uavland_jax.evaluation.vehicles import PLANTS, columns_table, store, vehicle_fields

WIND_SPEEDS = (0.0, 2.0, 4.0, 6.0)  # m/s
SIGMAS = (0.0, 2.0)


def evaluate_disturbances(controllers: dict, env_params: EnvParams, episodes: int, seed: int, trajectories,
                          window_len: int) -> dict:
    """The two sections, for `controllers` (name -> make(env) -> Controller) on `env_params`'s vehicle."""
    env_params = env_params.replace(**ACCELEROMETER)
    results = {"landing_wind": {}, "landing_plant": {},
               "disturbances_meta": dict(wind_speeds=list(WIND_SPEEDS), sigmas=list(SIGMAS), window_len=window_len,
                                         gust_intensity=env_params.gust_intensity, gust_length=env_params.gust_length,
                                         drag_coeff=env_params.drag_coeff, vehicle=vehicle_fields(env_params),
                                         accelerometer=ACCELEROMETER,
                                         plants={label: vehicle_fields(env_params.replace(**fields))
                                                 for label, fields in PLANTS.items()})}
    windy = Evaluator(controllers, episodes, seed, trajectories, env_params, windy=True)
    for name in controllers:
        for sigma in SIGMAS:
            for speed in WIND_SPEEDS:
                store(results, "landing_wind", windy, name, Condition("landing", sigma, window_len, speed), str(speed))
    for label, fields in PLANTS.items():
        vehicle = Evaluator(controllers, episodes, seed, trajectories, env_params.replace(**fields))
        for name in controllers:
            for sigma in SIGMAS:
                store(results, "landing_plant", vehicle, name, Condition("landing", sigma, window_len), label)
    return results


def disturbance_tables(results: dict) -> list[Table]:
    window = results["disturbances_meta"]["window_len"]
    meta = results["disturbances_meta"]
    return [
        columns_table(results, "landing_wind", [f"wind {float(w):g} m/s" for w in meta["wind_speeds"]],
                      f"Beyond the paper: landing under steady wind with gusts (std {meta['gust_intensity']:g} x "
                      f"the speed, correlation time {meta['gust_length']:g} m / the speed), window L = {window}: "
                      f"{SUCCESS} / crashes / timeouts"),
        columns_table(results, "landing_plant", list(meta["plants"]),
                      f"Beyond the paper: landing on another vehicle, no retraining, window L = {window}: "
                      f"{SUCCESS} / crashes / timeouts"),
    ]
