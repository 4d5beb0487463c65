"""Brax's own PPO and SAC (`brax.training.agents`), unchanged, on our registered environment.

The agents give the horizontal velocity and learn the same module as our DDPG, through one of
two perceptions (the registry's `perception`):
- "raw": the raw observation, with Table 2 inside the env on the raw readings (action_dims=2);
- "kalman": `FilteredPerception`, our hybrid's perception: the agent reads the Kalman filter's
  estimate (the 8 numbers our actor reads) and Table 2 on that estimate, with vertical priority,
  flies vz, so the trained policy is our hybrid controller with Brax's network as the actor.
`TrajectoryMetrics` adds per-trajectory episode counts to the env's metrics, so Brax's own
evaluator reports landing success on each trajectory (`landing_by_trajectory`).
"""

from __future__ import annotations

import functools
import time
from typing import Callable

import jax
import jax.numpy as jnp
from brax.envs.base import State, Wrapper
from brax.training.acme import running_statistics, specs
from brax.training.agents.ppo import networks as ppo_networks
from brax.training.agents.ppo import train as ppo
from brax.training.agents.sac import networks as sac_networks
from brax.training.agents.sac import train as sac
from flax import struct

from uavland_jax.agents import registry
from uavland_jax.control.base import Controller
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.control.kalman import KalmanConfig, KalmanState
from uavland_jax.env.landing_rules import landing_vz
from uavland_jax.env.params import EnvParams
from uavland_jax.env.sensors import OBS_SIZE
from uavland_jax.env.uav_landing import UAVLanding, observed_height_dist

# Settings chosen on the four-trajectory mix at sigma 0 (benchmarks/train_speed.py), a few tries
# each: 64-unit layers (Brax's 256-wide SAC ran ~3x slower per update here); PPO starts with
# exploration noise 0.3 like our DDPG, and learned once observation normalisation was off and
# gradients clipped (changed together; with normalisation on, at noise 1.0 or 0.3, its greedy
# policy flew off and stayed lost for 20 M steps).
SAC_SETTINGS = dict(
    num_envs=128, batch_size=256, learning_rate=1e-3, discounting=0.95, reward_scaling=1.0, tau=0.005,
    min_replay_size=10_000, max_replay_size=200_000, grad_updates_per_step=8, normalize_observations=True,
    network_factory=functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=(64, 64)))
PPO_SETTINGS = dict(
    num_envs=1024, unroll_length=20, batch_size=512, num_minibatches=16, num_updates_per_batch=4,
    learning_rate=3e-4, entropy_cost=1e-3, discounting=0.95, gae_lambda=0.95, reward_scaling=1.0,
    normalize_observations=False, clipping_epsilon=0.2, max_grad_norm=1.0,
    network_factory=functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(64, 64),
                                      value_hidden_layer_sizes=(64, 64), noise_std_type="log", init_noise_std=0.3))
TRAINERS = {"sac": (sac.train, SAC_SETTINGS), "ppo": (ppo.train, PPO_SETTINGS)}
PERCEPTIONS = ("raw", "kalman")


def peer(algo: str) -> tuple[str, str]:
    """(learner, perception) of a Brax algorithm of the registry."""
    if registry.family_of(algo) != "brax":
        raise ValueError(f"{algo} is not one of Brax's agents")
    preset = registry.ALGOS[algo].preset
    return preset["learner"], preset["perception"]


def env_params(algo: str, params: EnvParams) -> EnvParams:
    """The env `algo` trains on: Table 2 inside it (2-D actions) on raw readings; with the filtered
    perception the wrapper flies vz, so the env takes 3-D actions."""
    return params.replace(action_dims=2 if peer(algo)[1] == "raw" else 3)


@struct.dataclass
class Perceived:
    """The env's state beside what the filtered perception keeps."""

    sim: object  # the env's own pipeline state
    reading: jax.Array  # the sensor's last reading (the env's observation: its held readings repeat it)
    belief: KalmanState


class FilteredPerception(Wrapper):
    """The agent observes the filter's estimate and gives (vx, vy) in [-1, 1]; the hybrid policy's
    Table 2 flies vz. The filter's belief lives in the pipeline state, so Brax's auto-reset (which
    restores the first pipeline state and observation) restarts it with the episode."""

    def __init__(self, env, kalman: KalmanConfig = KalmanConfig()):
        if env.params.action_dims != 3:
            raise ValueError("the filtered perception flies vz itself: give an env with action_dims=3")
        super().__init__(env)
        self.policy = HybridStrategy(env.params, filter="kalman", kalman=kalman)

    @property
    def observation_size(self) -> int:
        return self.policy.actor_input_size

    @property
    def action_size(self) -> int:
        return 2

    def _perceived(self, state: State, belief: KalmanState) -> State:
        return state.replace(pipeline_state=Perceived(state.pipeline_state, state.obs, belief),
                             obs=self.policy.actor_input(belief))

    def reset(self, rng):
        state = self.env.reset(rng)
        return self._perceived(state, self.policy.perceive_first(state.obs))

    def step(self, state, action):
        p = state.pipeline_state
        command = self.policy.command(action, p.belief, p.sim.episode.task)
        stepped = self.env.step(state.replace(pipeline_state=p.sim, obs=p.reading), self.velocity_to_action(command))
        return self._perceived(stepped, self.policy.perceive(p.belief, command, stepped.obs))


class TrajectoryMetrics(Wrapper):
    """Adds `ended_<name>` and `landed_<name>` (1 on the step an episode of that trajectory
    ends, or lands) to the metrics; summed over an episode by Brax's evaluator."""

    def __init__(self, env: UAVLanding):
        super().__init__(env)
        self.names = env.trajectory_names

    def _with_counts(self, state: State) -> State:
        trajectory = state.pipeline_state.episode.trajectory
        metrics = dict(state.metrics)
        for i, name in enumerate(self.names):
            on = (trajectory == i).astype(jnp.float32)
            metrics[f"ended_{name}"] = on * state.done
            metrics[f"landed_{name}"] = on * state.metrics["success"]
        return state.replace(metrics=metrics)

    def reset(self, rng):
        return self._with_counts(self.env.reset(rng))

    def step(self, state, action):
        return self._with_counts(self.env.step(state, action))


def landing_by_trajectory(metrics: dict, names) -> dict:
    """{trajectory: landing success fraction} from Brax evaluation metrics of TrajectoryMetrics."""
    return {name: float(metrics[f"eval/episode_landed_{name}"])
            / max(float(metrics[f"eval/episode_ended_{name}"]), 1e-9)
            for name in names}


class Stop(Exception):
    """Raised from a progress callback to end a Brax training run early."""


def train(algo: str, env: UAVLanding, num_timesteps: int, num_evals: int, seed: int = 0,
          num_eval_envs: int = 1024, progress: Callable[[int, dict], None] = lambda step, metrics: None,
          kalman: KalmanConfig = KalmanConfig(), **overrides):
    """Runs Brax's `algo` (a registry name: brax-sac, brax-ppo, brax-sac-kf, brax-ppo-kf) on `env`
    (of `env_params(algo, ...)`). `progress(step, metrics)` is Brax's progress_fn; it may raise
    `Stop` to end the run. Returns Brax's (make_policy, params, metrics), or None when stopped."""
    learner, perception = peer(algo)
    if env.params.action_dims != env_params(algo, env.params).action_dims:
        raise ValueError(f"{algo} trains on an env of env_params({algo!r}, ...)")
    fn, settings = TRAINERS[learner]
    wrapped = TrajectoryMetrics(env)
    if perception == "kalman":
        wrapped = FilteredPerception(wrapped, kalman)
    run = functools.partial(
        fn, environment=wrapped, eval_env=wrapped, num_timesteps=num_timesteps, num_evals=num_evals,
        episode_length=env.params.max_steps, num_eval_envs=num_eval_envs, seed=seed, deterministic_eval=True,
        progress_fn=progress, **dict(settings, **overrides))
    try:
        return run()
    except Stop:
        return None


def timed_progress(names, target: float, budget_s: float, on_eval: Callable[[dict], None]):
    """A progress callback that times training apart from Brax's evaluations and stops the run
    once every trajectory lands at least `target` (fraction) or `budget_s` of training passed.
    Calls `on_eval(record)` with {step, train_s, landing} at every evaluation."""
    start = time.perf_counter()

    def progress(step, metrics):
        train_s = time.perf_counter() - start - float(metrics.get("eval/walltime", 0.0))
        landing = landing_by_trajectory(metrics, names)
        on_eval(dict(step=int(step), train_s=train_s, landing=landing))
        if min(landing.values()) >= target or train_s > budget_s:
            raise Stop

    return progress


# Saving and using a trained Brax policy: {"normalizer": ..., "policy": ...} as a checkpoint.
_NETWORKS = {"sac": sac_networks, "ppo": ppo_networks}


def settings(algo: str) -> dict:
    """The Brax settings `algo` trains with (its learner's)."""
    return TRAINERS[peer(algo)[0]][1]


def observation_size(algo: str) -> int:
    return OBS_SIZE if peer(algo)[1] == "raw" else HybridStrategy(EnvParams()).actor_input_size


def _networks(algo: str, action_size: int = 2):
    normalize = running_statistics.normalize if settings(algo)["normalize_observations"] else (lambda x, y: x)
    return settings(algo)["network_factory"](observation_size(algo), action_size,
                                             preprocess_observations_fn=normalize)


def policy_state(params) -> dict:
    """The part of Brax's returned params that acting needs, as a checkpointable pytree."""
    return {"normalizer": params[0], "policy": params[1]}


def policy_template(algo: str) -> dict:
    """A pytree shaped like `policy_state`'s, to restore a checkpoint into."""
    networks = _networks(algo)
    normalizer = running_statistics.init_state(specs.Array((observation_size(algo),), jnp.dtype("float32")))
    return {"normalizer": normalizer, "policy": networks.policy_network.init(jax.random.PRNGKey(0))}


def brax_controller(algo: str, state: dict, env: UAVLanding, kalman: KalmanConfig = KalmanConfig()) -> Controller:
    """The greedy Brax policy for vx, vy and Table 2 for vz (env action_dims=3): on the raw
    observation, or (filtered perception) our hybrid controller with Brax's network as its actor."""
    if env.params.action_dims != 3:
        raise ValueError("the Brax controller needs an env with action_dims=3 (it gives vz itself)")
    learner, perception = peer(algo)
    policy = _NETWORKS[learner].make_inference_fn(_networks(algo))((state["normalizer"], state["policy"]),
                                                                    deterministic=True)
    if perception == "kalman":
        hybrid = HybridStrategy(env.params, filter="kalman", kalman=kalman)
        return hybrid_controller(env, hybrid, lambda x: policy(x, jax.random.PRNGKey(0))[0])
    p = env.params

    def act(carry, obs):
        action, _ = policy(obs, jax.random.PRNGKey(0))  # deterministic: the key is unused
        vz = landing_vz(*observed_height_dist(obs), p)
        return carry, env.velocity_to_action(jnp.concatenate([action * p.uav_vxy_max, vz[None]]))

    return Controller(lambda obs, episode: jnp.zeros(()), act)
