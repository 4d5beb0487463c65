"""Which actor a run keeps (train.py --keep): the in-training evaluation of every seed's actor,
its score (the best score so far is kept), and the cells it records.

- "mean": the mean of landing success and TSR over a (task, trajectory, sigma) grid, fresh
  episodes at each evaluation, no window;
- "targets": the robust targets' judgement (evaluation/targets.py): how many of the targets
  (landing by sigma with and without the window, tracking against the PID's, each on every
  trajectory) it meets, then the widest worst margin; the same episodes at every evaluation, so
  that two actors are compared on equal terms.
"""

from __future__ import annotations

import jax
import numpy as np

from uavland_jax import distributed
from uavland_jax.agents.off_policy import OffPolicyTrainer
from uavland_jax.control import pid_controller
from uavland_jax.env import UAVLanding
from uavland_jax.env.params import LANDING, TRACKING
from uavland_jax.evaluation.protocols import task_grid
from uavland_jax.evaluation.targets import (
    LANDING_CONDITIONS,
    TRACKING_CONDITIONS,
    target_grid,
    target_margins,
    target_score,
)

EVAL_SIGMAS = (0.0, 1.0, 2.0, 4.0)
GRID_METRICS = {LANDING: "landing", TRACKING: "tsr"}  # what task_grid scores in each task


class MeanRule:
    """The rule before --keep: landing success and TSR weighed alike, fresh episodes each evaluation."""

    def __init__(self, trainer: OffPolicyTrainer, eval_env: UAVLanding, episodes: int):
        self.names = eval_env.trajectory_names
        self._grid = jax.jit(jax.vmap(lambda p, k: task_grid(eval_env, trainer.controller(p, eval_env), k, EVAL_SIGMAS,
                                                             episodes, mesh=trainer.mesh), in_axes=(0, None)))

    def evaluate(self, policy_params, epoch_index: int):
        """Per seed: the grid's scores, shape (seeds, tasks, trajectories, sigmas)."""
        return distributed.to_host(self._grid(policy_params, jax.random.PRNGKey(epoch_index)))

    def score(self, scores) -> np.ndarray:
        return scores.mean(axis=(1, 2, 3))

    def sigma0_landing(self, scores) -> np.ndarray:
        """(seeds, trajectories): landing success at sigma 0, without the window."""
        return scores[:, LANDING, :, 0]

    def record(self, scores) -> dict:
        return cells_record({metric: (EVAL_SIGMAS, scores[:, task]) for task, metric in GRID_METRICS.items()},
                            self.names)

    @staticmethod
    def describe(score: float) -> str:
        return f"mean landing and TSR {100 * score:.1f} % over the grid"


class TargetsRule:
    """The robust targets' judgement on fixed episodes (the PID flies them once, at the first evaluation)."""

    KEY = 7  # the grid's episodes (fixed: every evaluation flies the same ones)

    def __init__(self, trainer: OffPolicyTrainer, eval_env: UAVLanding, episodes: int):
        self.names = eval_env.trajectory_names
        key = jax.random.PRNGKey(self.KEY)
        grid = lambda controller: target_grid(eval_env, controller, key, episodes, mesh=trainer.mesh)  # noqa: E731
        self._pid_grid, self._pid = jax.jit(lambda: grid(pid_controller(eval_env))), None
        self._grid = jax.jit(jax.vmap(lambda p: grid(trainer.controller(p, eval_env))))

    def evaluate(self, policy_params, epoch_index: int):
        """Per seed: every condition's cells, shape (seeds, conditions, trajectories)."""
        if self._pid is None:
            self._pid = distributed.to_host(self._pid_grid())
        return distributed.to_host(self._grid(policy_params))

    def score(self, grids) -> np.ndarray:
        return np.asarray(target_score(jax.vmap(target_margins, in_axes=(0, None))(grids, self._pid)))

    def sigma0_landing(self, grids) -> np.ndarray:
        return grids[:, 0]  # LANDING_CONDITIONS begins with sigma 0 without the window

    def record(self, grids) -> dict:
        columns = {}  # metric -> sigma -> (seeds, trajectories)
        for c, (_, sigma, window, _) in enumerate(LANDING_CONDITIONS):
            columns.setdefault("landing" if window == 0 else f"landing_window{window}", {})[sigma] = grids[:, c]
        first = len(LANDING_CONDITIONS)
        columns["tsr"] = {sigma: grids[:, first + c] for c, (_, sigma, _) in enumerate(TRACKING_CONDITIONS)}
        record = cells_record({metric: (tuple(per_sigma), np.stack(list(per_sigma.values()), -1))
                               for metric, per_sigma in columns.items()}, self.names)
        record["eval/targets_met"] = float(np.floor(self.score(grids)).mean())  # mean over seeds
        return record

    def describe(self, score: float) -> str:
        met, total = int(score), len(LANDING_CONDITIONS + TRACKING_CONDITIONS) * len(self.names)
        return f"{met} of the {total} robust targets met on the in-training grid"


RULES = {"targets": TargetsRule, "mean": MeanRule}  # train.py --keep, the default first


def cells_record(metrics: dict, trajectory_names) -> dict:
    """{metric: (sigmas, per-seed values (seeds, trajectories, sigmas))} -> the record's cells
    (%), mean over seeds, and the spread when there are several."""
    record = {}
    for metric, (sigmas, values) in metrics.items():
        for t, name in enumerate(trajectory_names):
            for s, sigma in enumerate(sigmas):
                cell = 100 * np.asarray(values)[:, t, s]
                record[f"eval/{metric}_{name}_sigma{sigma:g}"] = float(cell.mean())
                if len(cell) > 1:
                    record[f"eval/{metric}_{name}_sigma{sigma:g}_std"] = float(cell.std(ddof=1))
    return record
