"""Why an exported controller crashes a crazyflow drone: how its landing episodes end.

    python benchmarks/vehicle_failures.py                           # pretrained/ddpg on hb_x500
    python benchmarks/vehicle_failures.py --plant cf2x_L250 --sigma 2

Landing on linear and random2 (the evaluator's seeded episodes; the window off unless --window), the
drone flown by the exported controller through JAX. Prints the shares of episodes landed, crashed on
the ground off the pad and crashed by tilting past crash_tilt_deg, the median distance to the pad at an
off-pad touchdown, the median time a crash took, and the median and 90th percentile of each
episode's peak tilt; then what the controller's filter believed before its crashes (distance and height
to the pad, true and estimated) and how long the crashed and the landed episodes flew low (below
LOW m) beyond land_dist.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import uavland_jax  # noqa: F401  (switches SciPy's array API on before SciPy loads)
from uavland_jax.checks import nonnegative
from uavland_jax.control.hybrid import belief_of
from uavland_jax.deploy.export import exported_policy
from uavland_jax.deploy.numpy_controller import FormatError
from uavland_jax.env import vehicles
from uavland_jax.evaluation.metrics import alive_mask
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.rollout import rollout

LOW = 0.5  # m
BEFORE = (0.0, 1.0, 2.0)  # s before a crash


def recorder(policy):
    """record(state, action, carry): the true state's and the filter's distance and height to the pad (the
    belief is the one the row's action came from: it read the row before)."""
    def record(state, action, carry):
        sim, mean = state.pipeline_state, policy.estimate(belief_of(carry)).mean
        return dict(done=state.done, crash=state.metrics["crash"], success=state.metrics["success"],
                    dist=state.metrics["dist"], height=state.metrics["height"], tilt=vehicles.tilt(sim.body),
                    est_dist=jnp.linalg.norm(mean[6:8] - mean[0:2]), est_height=mean[2] - mean[8])
    return record


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy-file", type=Path, default=Path("pretrained/ddpg"))
    parser.add_argument("--plant", default="hb_x500", choices=vehicles.DRONES)
    parser.add_argument("--sigma", type=float, default=0.0)
    parser.add_argument("--episodes", type=int, default=200, help="per trajectory")
    parser.add_argument("--window", type=int, default=0, help="the intermittent window's length (steps)")
    args = parser.parse_args()
    if args.episodes < 1 or args.window < 0 or not nonnegative(args.sigma):
        parser.error("--episodes must be positive, --window at least 0 and --sigma finite and at least 0")
    try:
        saved = exported_policy(args.policy_file)
        evaluator = Evaluator({}, args.episodes, 0, ("linear", "random2"), saved.env_params.replace(plant=args.plant))
    except (FormatError, ValueError) as error:
        parser.exit(1, f"error: {error}\n")
    env, p = evaluator.env, evaluator.env.params
    key, episodes = evaluator.episodes_of(Condition("landing", args.sigma, args.window))
    n = episodes.task.shape[0]
    rows = jax.jit(lambda k: rollout(env, saved.controller(env), k, n, p.max_steps, episodes, recorder(saved.hybrid),
                                     record_carry=True))(key)
    rows = {k: np.asarray(v) for k, v in rows.items()}
    alive = np.asarray(alive_mask(jnp.asarray(rows["done"]))) > 0
    last = alive.sum(0) - 1  # the row of each episode's final state (row t: after t steps)
    end = {k: v[last, np.arange(n)] for k, v in rows.items()}
    crash, landed = end["crash"] > 0, end["success"] > 0
    tilted = crash & (end["tilt"] > np.deg2rad(p.crash_tilt_deg))
    off_pad = crash & ~tilted & (end["height"] <= 0.0)
    peak = np.degrees(np.where(alive, rows["tilt"], 0.0).max(0))
    window = f"window L = {args.window}" if args.window else "no window"
    print(f"{args.policy_file} on {args.plant}, sigma {args.sigma:g}, {window}, {n} episodes (linear, random2):")
    print(f"landed {100 * landed.mean():.1f} %, crashed {100 * crash.mean():.1f} %: on the ground off the pad "
          f"{100 * off_pad.mean():.1f} %, tilted past {p.crash_tilt_deg:g} deg {100 * tilted.mean():.1f} %")
    if off_pad.any():
        print(f"off-pad touchdowns: median {np.median(end['dist'][off_pad]):.2f} m from the pad")
    if crash.any():
        print(f"a crash took a median {np.median(last[crash]) * p.dt:.2f} s")
    print(f"peak tilt per episode: median {np.median(peak):.1f} deg, 90th percentile {np.percentile(peak, 90):.1f} deg")
    crashed = np.flatnonzero(crash)
    for before in BEFORE if crash.any() else ():
        row = np.maximum(last[crashed] - round(before / p.dt), 0)
        at = {k: np.median(rows[k][row, crashed]) for k in ("dist", "est_dist", "height", "est_height")}
        print(f"{before:g} s before a crash (medians): distance {at['dist']:.2f} m, estimated {at['est_dist']:.2f} m; "
              f"height {at['height']:.2f} m, estimated {at['est_height']:.2f} m")
    low = (alive & (rows["height"] < LOW) & (rows["dist"] > p.land_dist)).sum(0) * p.dt
    for name, chosen in (("crashed", crash), ("landed", landed)):
        if chosen.any():
            print(f"below {LOW:g} m and beyond land_dist: the {name} episodes a median {np.median(low[chosen]):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
