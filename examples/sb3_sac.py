"""Stable-Baselines3's SAC on the Gymnasium env, to show the adapter works with a standard
Gymnasium learner (SB3 needs PyTorch, so it is not among the project's dependencies):

    pip install -e ".[gym]" torch==2.13.0 stable-baselines3==2.9.2
    python examples/sb3_sac.py --steps 20000

The easy setting of the learning tests: a landing from within 1 m of a platform on a straight
line at 1-2 m/s, no sensor noise; Table 2 flies the vertical inside the env (action_dims=2), SAC
the horizontal from the raw readings. Prints the greedy landing rate and return over --episodes
episodes before and after training, and the training time.
"""

import argparse
import time

import gymnasium
import numpy as np
from stable_baselines3 import SAC

import uavland_jax.gym  # noqa: F401  (registers UAVLanding-v0)

EASY = dict(trajectory="linear", linear_speed=(1.0, 2.0), init_offset_max=1.0, noise_std=0.0)


def greedy(model, episodes: int, seed: int) -> tuple[float, float]:
    """(landing rate, mean return) of the model's deterministic policy on fresh episodes."""
    env = gymnasium.make("UAVLanding-v0", **EASY)
    landed, returns = 0, []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total, done = total + reward, terminated or truncated
        landed += info["success"] > 0
        returns.append(total)
    return landed / episodes, float(np.mean(returns))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    model = SAC("MlpPolicy", gymnasium.make("UAVLanding-v0", **EASY), seed=args.seed, learning_starts=1000, verbose=0)
    before = greedy(model, args.episodes, 10_000)
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    seconds = time.perf_counter() - start
    after = greedy(model, args.episodes, 10_000)
    print(f"SB3 SAC, {args.steps} env steps in {seconds:.0f} s ({args.steps / seconds:.0f} steps/s); greedy over "
          f"{args.episodes} episodes: landing {100 * before[0]:.0f} % -> {100 * after[0]:.0f} %, "
          f"return {before[1]:.0f} -> {after[1]:.0f}")


if __name__ == "__main__":
    main()
