"""How well the Kalman filter's online sigma estimate knows the sensor's noise.

    python benchmarks/noise_estimate.py --episodes 200

Landing episodes on random2, the hybrid controller with a hovering actor (Table 2 descends,
the horizontal command is 0), for each filter setting and true sigma: the estimate's mean and
its worst relative error over the episodes after 10, 50 and 100 readings.
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import EnvParams, EpisodeParams, UAVLanding
from uavland_jax.control import HybridStrategy, KalmanConfig, hybrid_controller
from uavland_jax.control.kalman import noise_std_estimate

SETTINGS = {"default (priors)": KalmanConfig(), "no priors": KalmanConfig(known_start=False, platform_top=None)}
READINGS = (10, 50, 100)


def estimates(kalman: KalmanConfig, sigma: float, episodes: int, readings: int = max(READINGS)) -> np.ndarray:
    """(readings + 1, episodes) sigma estimates along hovering landing episodes at `sigma`: row r
    after r fused readings (the first act fuses nothing: the filter starts from the first one)."""
    env = UAVLanding(EnvParams(action_dims=3, trajectory="random2"))
    controller = hybrid_controller(env, HybridStrategy(env.params, kalman=kalman), lambda x: jnp.zeros(2))
    ones = jnp.ones(episodes, jnp.int32)
    batch = EpisodeParams(0 * ones, jnp.full(episodes, sigma, jnp.float32), 0 * ones, ones, 0 * ones,
                          jnp.zeros((episodes, 2)), jnp.zeros(episodes), jnp.ones(episodes))

    @jax.jit
    def run(keys):
        states = jax.vmap(env.reset_with)(keys, batch)

        def body(carry, _):
            state, ctrl = carry
            ctrl, action = jax.vmap(controller.act)(ctrl, state.obs)
            return (jax.vmap(env.step)(state, action), ctrl), noise_std_estimate(ctrl[0])

        ctrl = jax.vmap(controller.init)(states.obs, batch)
        return jax.lax.scan(body, (states, ctrl), None, length=readings + 1)[1]

    return np.asarray(run(jax.random.split(jax.random.key(5), episodes)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes per setting and sigma")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.5, 1.0, 2.0, 4.0])
    args = parser.parse_args()
    if args.episodes < 1 or any(s <= 0 for s in args.sigmas):
        parser.error("--episodes and every sigma must be positive")
    print("| filter | sigma | " + " | ".join(f"after {r}: mean, worst error" for r in READINGS) + " |")
    print("|---|---:|" + "---:|" * len(READINGS))
    for name, kalman in SETTINGS.items():
        for sigma in args.sigmas:
            est = estimates(kalman, sigma, args.episodes)
            cells = [f"{est[r].mean():.3f}, {np.abs(est[r] / sigma - 1).max() * 100:.0f} %" for r in READINGS]
            print(f"| {name} | {sigma:g} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
