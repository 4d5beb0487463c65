"""Every table's numbers for a set of controllers (eval.py's default job): tracking and landing
under each sigma, with and without the intermittent window, and the figures."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import uavland_jax
from uavland_jax.checks import require
from uavland_jax.env import PAPER_TRAJECTORIES, EnvParams
from uavland_jax.evaluation import plots
from uavland_jax.evaluation.cells import POLICY, Cell, add, summary
from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_summary, tracking_summary
from uavland_jax.evaluation.targets import DEFAULT_WINDOW
from uavland_jax.files import replaced


@dataclasses.dataclass(frozen=True)
class EvalSpec:
    """Which episodes every controller flies."""

    episodes: int = 1000
    """episodes per trajectory and condition"""
    seed: int = 0
    """seed of the episodes (the same for every controller)"""
    sigmas: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0)
    """the noise sweep (sigma 0 is always added)"""
    window_len: int = DEFAULT_WINDOW
    """intermittent window L (steps)"""
    trajectories: tuple[str, ...] = PAPER_TRAJECTORIES
    """platform trajectories, one row each"""
    dump: Path | None = None
    """save every episode's per-step records here (npz, ~60 kB an episode)"""

    def validate(self) -> None:
        require(self.episodes >= 1, f"--episodes must be positive, got {self.episodes}")
        require(0 <= self.seed < 2**31, f"--seed must be in [0, 2^31), got {self.seed}")
        require(self.episodes * len(self.trajectories) < 2**31, f"--episodes is too large: {self.episodes}")
        require(self.dump is None or not self.dump.exists() or self.dump.is_dir(),
                f"--dump {self.dump} is a file, not a folder")
        EnvParams(trajectory=self.trajectories, noise_std=self.noise_sweep, window_len=self.window_len)

    def rollout_bytes(self, max_steps: int) -> int:
        """About what one condition's rollout holds: every step's records of every episode
        (10 float32 values a step, 45 with --dump), on the device and copied to the host."""
        values = 45 if self.dump is not None else 10
        return 2 * (max_steps + 1) * self.episodes * len(self.trajectories) * values * 4

    @property
    def noise_sweep(self) -> tuple[float, ...]:
        return tuple(sorted(set(self.sigmas) | {0.0}))


def evaluate(controllers: dict, widths: dict, env_params: EnvParams, spec: EvalSpec, mesh=None, about=None) -> dict:
    """Every table's numbers, in the shape of results.json. `controllers` maps names to
    make(env) -> Controller; `widths` (Table A5) labels to the same; `about` goes into the meta."""
    evaluator = Evaluator(dict(controllers, **{f"width/{k}": v for k, v in widths.items()}),
                          spec.episodes, spec.seed, spec.trajectories, env_params, mesh)
    sigmas = spec.noise_sweep
    results = {
        "meta": dict(package_version=uavland_jax.__version__, episodes=spec.episodes, seed=spec.seed,
                     sigmas=list(sigmas), window_len=spec.window_len, trajectories=list(spec.trajectories),
                     landing_window_latest=evaluator.env.params.landing_window_latest, **(about or {}),
                     rates_in="percent", intervals="99.7 %: mean +- 3 standard errors; Wilson (z = 3) for rates"),
        "tracking": {}, "intermittent": {}, "landing": {}, "noise": {}, "landing_noise": {}, "landing_intermittent": {},
    }
    for name in controllers:
        for sigma in sigmas:
            tracking = run_split(evaluator, name, Condition("tracking", sigma), spec)
            landing = run_split(evaluator, name, Condition("landing", sigma), spec)
            windowed = run_split(evaluator, name, Condition("landing", sigma, spec.window_len), spec)
            for trajectory in spec.trajectories:
                add(results, Cell("noise", name, trajectory, sigma, None, tracking_summary(tracking[trajectory])))
                add(results, Cell("landing_noise", name, trajectory, sigma, None, landing_summary(landing[trajectory])))
                add(results, Cell("landing_intermittent", name, trajectory, sigma, None,
                                  landing_summary(windowed[trajectory])))
        for trajectory in spec.trajectories:  # Tables 3 and 5: the sweeps' sigma-0 cells
            for table, sweep in (("tracking", "noise"), ("landing", "landing_noise")):
                add(results, Cell(table, name, trajectory, None, None, summary(results, sweep, name, trajectory, 0.0)))
        tracking = run_split(evaluator, name, Condition("tracking", 0.0, spec.window_len), spec)
        for trajectory, m in tracking.items():
            add(results, Cell("intermittent", name, trajectory, None, None, tracking_summary(m)))
    if widths:
        results["width"] = {}
        for label, make in widths.items():
            if make is controllers.get(POLICY):  # the first checkpoint's sweep is already done
                results["width"][label] = results["noise"][POLICY]
                continue
            for sigma in sigmas:
                tracking = run_split(evaluator, f"width/{label}", Condition("tracking", sigma), spec)
                for trajectory, m in tracking.items():
                    add(results, Cell("width", label, trajectory, sigma, None, tracking_summary(m)))
    return results


def run_split(evaluator: Evaluator, name: str, condition: Condition, spec: EvalSpec) -> dict:
    """One condition for one controller, split by trajectory; with spec.dump its records saved too."""
    metrics, records = evaluator.run(name, condition, dump=spec.dump is not None)
    if records is not None:
        spec.dump.mkdir(parents=True, exist_ok=True)
        stem = (f"{name.replace('/', '_').replace(' ', '_').replace(':', '')}_{condition.task}"
                f"_sigma{condition.sigma:g}_L{condition.window_len}")
        with replaced(spec.dump / f"{stem}.npz") as tmp:
            np.savez_compressed(tmp, **records, trajectory_names=np.array(evaluator.trajectories))
    return evaluator.per_trajectory(metrics)


def write_figures(controllers: dict, env_params: EnvParams, spec: EvalSpec, results: dict, out: Path,
                  run_dir: Path | None) -> None:
    """Fig. 7 and 9 from one sigma-0 episode per trajectory, Fig. 8, and the run's learning curve."""
    single = Evaluator(controllers, 1, spec.seed, spec.trajectories, env_params)
    tracking, landing = {}, {}
    for name in controllers:
        for task, paths in (("tracking", tracking), ("landing", landing)):
            _, records = single.run(name, Condition(task, 0.0), dump=True)
            done = records["done"]
            for i, trajectory in enumerate(spec.trajectories):
                end = int(np.argmax(done[1:, i] > 0)) + 2 if done[1:, i].any() else len(done)
                uav, plat = records["uav_pos"][:end, i], records["plat_pos"][:end, i]
                paths.setdefault(name, {})[trajectory] = (uav, plat) if task == "landing" else (uav[:, :2], plat[:, :2])
    plots.tracking_paths(tracking, out)
    plots.landing_paths(landing, out)
    plots.noise_curves(results, out)
    if run_dir is not None and (run_dir / "metrics.jsonl").is_file():
        plots.learning_curve(run_dir / "metrics.jsonl", out)
