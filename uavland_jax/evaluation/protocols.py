"""The paper's evaluation protocols, vectorised: every episode of one condition (task, sigma,
intermittent window) for all trajectories runs in one jitted rollout, compiled once per
controller for every condition (the task is a traced per-episode value; once for all the
controllers of one WithParams program, such as a run's agents), and every controller
sees the same episodes (same seeds, so the same starts, platform motion, noise and windows).
A window starts where the env's rule puts it (sensors.window_start): in a landing episode
within the first landing_window_latest steps, so it falls while the UAV is in the air."""

from __future__ import annotations

import dataclasses
import functools
import sys
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax.control.base import Controller, HostController, WithParams
from uavland_jax.control.scaled import scaled_controller
from uavland_jax.env import PAPER_TRAJECTORIES, EnvParams, EpisodeParams, UAVLanding
from uavland_jax.env.dynamics import gust_law
from uavland_jax.env.params import LANDING, TASKS, TRACKING
from uavland_jax.env.scaling import scaled_params
from uavland_jax.env.sensors import window_start
from uavland_jax.evaluation.intervals import mean_interval, wilson_interval
from uavland_jax.evaluation.metrics import episode_metrics
from uavland_jax.rollout import HostRollout, env_keys, record_everything, record_metrics, rollout


def episode_batch(params: EnvParams, trajectory, noise_std, task, window_len=0, window_u=0.0, wind_speed=0.0,
                  heading_u=0.0) -> EpisodeParams:
    """The per-episode parameters of a batch of evaluation episodes, from per-episode arrays
    (scalars broadcast to `trajectory`'s shape): the one place they are laid out. A window starts
    where the env's rule puts it, from the U(0, 1) draw `window_u`; the steady wind of
    `wind_speed` (m/s) blows toward the heading 2 pi `heading_u`, with the env's gusts."""
    trajectory = jnp.asarray(trajectory, jnp.int32)
    as_batch = lambda x, dtype: jnp.broadcast_to(jnp.asarray(x, dtype), trajectory.shape)  # noqa: E731
    task, window_len = as_batch(task, jnp.int32), as_batch(window_len, jnp.int32)
    speed, heading = as_batch(wind_speed, jnp.float32), 2 * jnp.pi * as_batch(heading_u, jnp.float32)
    return EpisodeParams(trajectory=trajectory, noise_std=as_batch(noise_std, jnp.float32), window_len=window_len,
                         window_start=window_start(as_batch(window_u, jnp.float32), window_len, task, params),
                         task=task, wind=speed[..., None] * jnp.stack([jnp.cos(heading), jnp.sin(heading)], -1),
                         **dict(zip(("gust_std", "gust_tau"), gust_law(speed, params))))


def task_grid(env: UAVLanding, controller: Controller, key, sigmas, episodes: int, tasks=(LANDING, TRACKING),
              mesh=None):
    """Greedy scores per (task in `tasks`, trajectory of `env`, sigma), each over `episodes` fresh
    episodes, no intermittent window, all in one rollout (jittable; train.py's periodic
    evaluation): the landing success fraction of landing episodes, the tracking success rate
    (fraction of steps within track_dist) of tracking ones. Shape (tasks, trajectories, sigmas)."""
    num_m, num_t, num_s = len(tasks), len(env.trajectory_names), len(sigmas)
    task, traj, sig = jnp.meshgrid(jnp.asarray(tasks, jnp.int32), jnp.arange(num_t),
                                   jnp.asarray(sigmas, jnp.float32), indexing="ij")
    batch = episode_batch(env.params, jnp.repeat(traj.reshape(-1), episodes), jnp.repeat(sig.reshape(-1), episodes),
                          jnp.repeat(task.reshape(-1), episodes))
    groups = tuple((t, num_s * episodes) for _ in tasks for t in range(num_t))  # the batch's trajectory runs
    score = episode_scores(env, controller, key, batch, groups, mesh)
    return score.reshape(num_m, num_t, num_s, episodes).mean(-1)


def episode_scores(env: UAVLanding, controller: Controller, key, batch: EpisodeParams, groups, mesh=None):
    """Per episode of `batch`, in one rollout (jittable): 1 or 0 for a landing episode (landed or
    not), the tracking success rate (fraction of steps within track_dist) for a tracking one."""
    n = batch.task.shape[0]
    mesh = mesh if mesh is not None and n % mesh.size == 0 else None
    metrics = episode_metrics(rollout(env, controller, key, n, env.params.max_steps, batch, mesh=mesh, groups=groups))
    return jnp.where(batch.task == TRACKING, metrics["tsr"] / 100.0, metrics["landed"])


def landing_grid(env: UAVLanding, controller: Controller, key, sigmas, episodes: int, mesh=None):
    """Landing success (fraction) per (trajectory of `env`, sigma). Shape (trajectories, sigmas)."""
    return task_grid(env, controller, key, sigmas, episodes, tasks=(LANDING,), mesh=mesh)[0]


@dataclasses.dataclass(frozen=True)
class Condition:
    task: str  # "tracking" (§4.2, altitude held at 5 m) or "landing" (§4.3)
    sigma: float  # sensor noise, m and m/s
    window_len: int = 0  # intermittent window L, steps
    wind_speed: float = 0.0  # steady wind, m/s, with the env's gusts (the evaluator's env must be windy)

    @property
    def key_index(self) -> int:
        """The same index, so the same episodes, for every controller, task and wind speed (the
        wind's heading and gusts too: only the speed differs between two wind speeds' episodes)."""
        return int(round(self.sigma * 1000)) * 10_000 + self.window_len


class Evaluator:
    """Runs conditions for named controllers over `episodes` episodes per trajectory.

    `controllers` maps a name to `make(env) -> Controller` (or HostController); the envs take 3-D actions, so the
    hybrid policy's rules and the PID's Table 2 both run outside the env. With `scale`, the task is
    `env_params`' scaled (env/scaling.py), the controllers fly it through control/scaled.py, and a
    condition's sigma and wind speed, in the paper's units, are scaled alike: its episodes are the
    paper-scale condition's, scaled."""

    def __init__(self, controllers: dict[str, Callable], episodes: int, seed: int = 0,
                 trajectories=PAPER_TRAJECTORIES, env_params: EnvParams | None = None, mesh=None, windy: bool = False,
                 scale: float = 1.0):
        if scale != 1.0:
            controllers = {name: scaled_controller(make, scale) for name, make in controllers.items()}
            env_params = scaled_params(env_params or EnvParams(), scale)
        self.controllers, self.episodes, self.seed, self.scale = controllers, episodes, seed, scale
        # Split the episodes over the mesh's devices when they divide evenly (else one device).
        self.mesh = mesh if mesh is not None and (len(trajectories) * episodes) % mesh.size == 0 else None
        self.trajectories = tuple(trajectories)
        # The conditions set every per-episode value; `windy` compiles the wind in (for wind_speed > 0).
        self.env = UAVLanding((env_params or EnvParams()).replace(
            action_dims=3, trajectory=self.trajectories, task=TASKS, noise_std=0.0, window_len=0,
            wind_speed=1.0 if windy else 0.0))
        self._compiled = {}
        self._reported = set()  # trajectories whose clipped motion was reported

    def episodes_of(self, condition: Condition) -> tuple[jax.Array, EpisodeParams]:
        """The key and per-episode parameters of a condition (all trajectories, `episodes` each)."""
        key = jax.random.fold_in(jax.random.key(self.seed), condition.key_index)
        key_reset, key_window = jax.random.split(key)
        n = len(self.trajectories) * self.episodes
        heading = jax.random.uniform(jax.random.fold_in(key, 1), (n,))
        trajectory = jnp.repeat(jnp.arange(len(self.trajectories)), self.episodes)
        return key_reset, episode_batch(
            self.env.params, trajectory, condition.sigma * self.scale, TASKS.index(condition.task),
            condition.window_len, jax.random.uniform(key_window, (n,)), condition.wind_speed * self.scale, heading)

    def _run(self, name: str, dump: bool):
        """run(key, episodes) for a controller; controllers of one WithParams program share its compilation."""
        make = self.controllers[name]
        if isinstance(make, WithParams):
            cache_key = (make.program, dump)
            if cache_key not in self._compiled:
                self._compiled[cache_key] = jax.jit(self._device_run(lambda params: make.build(params, self.env), dump))
            return functools.partial(self._compiled[cache_key], make.params)
        cache_key = (name, dump)
        if cache_key not in self._compiled:
            env = self.env
            controller = make(env)
            record = record_everything if dump else record_metrics
            # run(key or one key per episode, episodes): the batch's size is the episodes'.
            if isinstance(controller, HostController):  # outside JAX: the env jitted, the loop in Python
                host = HostRollout(env, controller, record)
                metrics = jax.jit(episode_metrics)

                def run(key, episodes):
                    records = host(key, episodes.task.shape[0], env.params.max_steps, episodes)
                    return metrics(records), (records if dump else None)

                self._compiled[cache_key] = run
                return run

            run = self._device_run(lambda _: controller, dump)
            self._compiled[cache_key] = jax.jit(functools.partial(run, None))
        return self._compiled[cache_key]

    def _device_run(self, controller_of: Callable, dump: bool) -> Callable:
        """run(params, key, episodes) of the controller `controller_of(params)`, in JAX."""
        env, record = self.env, record_everything if dump else record_metrics

        def run(params, key, episodes):
            n = episodes.task.shape[0]
            mesh = self.mesh if self.mesh is not None and n % self.mesh.size == 0 else None
            # The conditions' batches are trajectory-major (episodes_of); a subset flown again is not.
            groups = tuple((t, self.episodes) for t in range(len(self.trajectories)))
            groups = groups if n == len(self.trajectories) * self.episodes else None
            records = rollout(env, controller_of(params), key, n, env.params.max_steps, episodes, record, mesh, groups)
            return episode_metrics(records), (records if dump else None)

        return run

    def run(self, name: str, condition: Condition, dump: bool = False):
        """Per-episode metrics (numpy, trajectory-major) and, with `dump`, every per-step record.
        `window_seen` says whether the episode lived to its window's first held reading."""
        if condition.wind_speed and not self.env.params.windy:
            raise ValueError("a condition with wind needs Evaluator(..., windy=True)")
        key, episodes = self.episodes_of(condition)
        metrics, records = self._run(name, dump)(key, episodes)
        metrics = {k: np.asarray(v) for k, v in metrics.items()}
        self._report_platform(metrics, condition)
        window_len, start = np.asarray(episodes.window_len), np.asarray(episodes.window_start)
        metrics["window_seen"] = (window_len > 0) & (start <= metrics["steps"])
        if records is not None:
            records = {k: np.asarray(v) for k, v in records.items()}
            records["trajectory"] = np.asarray(episodes.trajectory)
            records["window_start"] = np.asarray(episodes.window_start)
        return metrics, records

    def run_episodes(self, name: str, condition: Condition, indices) -> dict:
        """Every per-step record (numpy) of a few of the condition's episodes (`indices` into its
        trajectory-major batch), the very episodes `run` flies: their own keys and parameters."""
        key, episodes = self.episodes_of(condition)
        indices = jnp.asarray(indices)
        keys = env_keys(key, episodes.task.shape[0])[indices]
        _, records = self._run(name, dump=True)(keys, jax.tree.map(lambda x: x[indices], episodes))
        return {k: np.asarray(v) for k, v in records.items()}

    def _report_platform(self, metrics: dict, condition: Condition) -> None:
        """Says on stderr when a trajectory's platform went non-finite (every condition), and once
        an evaluation when the env had to clip its velocity to the speed bound or turn it at a wall."""
        for name, m in self.per_trajectory(metrics).items():
            invalid = int(m["platform_invalid"].sum())
            if invalid:
                print(f"warning: trajectory {name!r} gave a non-finite platform state in {invalid} of "
                      f"{self.episodes} episodes ({condition.task}, sigma {condition.sigma:g}); they ended as "
                      "failures", file=sys.stderr)
            clipped = float(m["platform_clipped_steps"].sum())
            if clipped and name not in self._reported:
                self._reported.add(name)
                print(f"note: trajectory {name!r} asked for motion the env changed (beyond the "
                      f"{self.env.params.platform_v_max:g} m/s bound or the arena) in {clipped:.0f} of "
                      f"{float(m['steps'].sum()):.0f} steps ({condition.task}, sigma {condition.sigma:g})",
                      file=sys.stderr)

    def per_trajectory(self, metrics: dict) -> dict:
        """Splits trajectory-major per-episode metrics into {trajectory: metrics}."""
        e = self.episodes
        return {name: {k: v[i * e:(i + 1) * e] for k, v in metrics.items()} for i, name in enumerate(self.trajectories)}


def tracking_summary(m: dict) -> dict:
    """RMSE x, RMSE y (m) and TSR (%) over episodes, each with its 99.7 % interval (mean +- 3 SE);
    with a camera, the mean share of steps it saw the platform (%)."""
    out = {"episodes": int(len(m["tsr"]))}
    for name in ("rmse_x", "rmse_y", "tsr"):
        mean, low, high = mean_interval(m[name])
        out.update({name: mean, f"{name}_ci_low": low, f"{name}_ci_high": high})
    return _with_in_view(out, m)


def _with_in_view(summary: dict, m: dict) -> dict:
    return dict(summary, in_view=float(np.mean(m["in_view"]))) if "in_view" in m else summary


def landing_summary(m: dict) -> dict:
    """Landing success, crash, invalid-platform and timeout (none of them within the episode)
    rates (%), success with its 99.7 % Wilson interval, the share of episodes that lived to
    their window (%) and, with a camera, the mean share of steps it saw the platform (%)."""
    n = int(len(m["landed"]))
    landed, crashed, invalid = m["landed"] > 0, m["crashed"] > 0, m["platform_invalid"] > 0
    successes = int(np.sum(landed))
    low, high = wilson_interval(successes, n)
    return _with_in_view({
        "success_rate": 100.0 * successes / n, "ci_low": 100.0 * low, "ci_high": 100.0 * high,
        "crash_rate": 100.0 * float(np.mean(crashed)), "platform_invalid_rate": 100.0 * float(np.mean(invalid)),
        "timeout_rate": 100.0 * float(np.mean(~landed & ~crashed & ~invalid)),
        "window_seen_rate": 100.0 * float(np.mean(m["window_seen"])), "episodes": n}, m)
