"""How crazyflow's drones follow our velocity command, for each way of making the Mellinger
controller's position setpoint (env/vehicles.py): a 2 m/s step in x for 2 s, then 0 m/s for 2 s,
from a level hover at 5 m. The leash 0 holds the setpoint where the vehicle is; a leash beyond any
distance reached is the freely integrated command.

    python benchmarks/vehicle_step_response.py          # needs the crazyflow extra

Prints one row per (drone, leash): vx after 0.25, 0.5, 1 and 2 s, the peak, the lowest vx after
the stop, the height lost, and the peak tilt.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

import uavland_jax  # noqa: F401  (switches SciPy's array API on before SciPy loads)
from uavland_jax.checks import require
from uavland_jax.env import vehicles

LEASHES = (0.0, 0.05, 0.1, 0.2, 0.3, 1e3)  # m; 1e3: free


def response(name: str, leash: float, dt: float = 0.05) -> dict:
    vehicle = vehicles.load(name)
    step = jax.jit(lambda pos, vel, body, c: vehicles.vehicle_step(pos, vel, body, c, vehicle, dt, leash))
    start = jnp.array([0.0, 0.0, 5.0])
    pos, vel, body = start, jnp.zeros(3), vehicles.initial_body(start, vehicle)
    vx, tilt = [], []
    for k in range(round(4.0 / dt)):
        command = jnp.array([2.0 if k * dt < 2.0 else 0.0, 0.0, 0.0])
        pos, vel, body = step(pos, vel, body, command)
        vx.append(float(vel[0]))
        tilt.append(float(np.degrees(vehicles.tilt(body))))
    at = lambda t: vx[round(t / dt) - 1]  # noqa: E731
    half = round(2.0 / dt)
    return {"drone": name, "leash": leash, "vx": [at(0.25), at(0.5), at(1.0), at(2.0)], "peak": max(vx),
            "after_stop": min(vx[half:]), "height_lost": float(start[2] - pos[2]), "tilt": max(tilt)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drones", nargs="+", default=["hb_x500", "cf2x_L250"], choices=vehicles.DRONES)
    args = parser.parse_args()
    try:
        require(vehicles.available(), f"this benchmark flies crazyflow's drones: {vehicles.EXTRA}")
    except ValueError as error:
        parser.exit(1, f"error: {error}\n")
    print("| drone | leash (m) | vx at 0.25 / 0.5 / 1 / 2 s (m/s) | peak | lowest after the stop | height lost (m) | "
          "peak tilt (deg) |\n|---|---:|---|---:|---:|---:|---:|")
    for name in args.drones:
        for leash in LEASHES:
            r = response(name, leash)
            print(f"| {name} | {'free' if leash >= 1e3 else f'{leash:g}'} | {' / '.join(f'{v:.2f}' for v in r['vx'])} "
                  f"| {r['peak']:.2f} | {r['after_stop']:.2f} | {r['height_lost']:.2f} | {r['tilt']:.1f} |")


if __name__ == "__main__":
    main()
