"""The robust targets a trained policy is held to (landing success by sigma on its worst
trajectory, without and with the intermittent window; tracking at least the PID's), and the
in-training grid that scores an actor the way they judge it (train.py --keep targets)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavland_jax.control.base import Controller
from uavland_jax.env import UAVLanding
from uavland_jax.env.params import LANDING, TRACKING
from uavland_jax.evaluation.protocols import episode_batch, episode_scores

DEFAULT_WINDOW = 50  # steps (2.5 s) of the intermittent window; the paper does not give its L
# Landing success (%) every trajectory must reach, by sigma, without and with the window L = DEFAULT_WINDOW.
LANDING_TARGETS = {0.0: 99.5, 1.0: 98.0, 2.0: 97.0, 4.0: 95.0}
WINDOW_TARGETS = {0.0: 99.0, 2.0: 97.0, 4.0: 93.0}
MEDIAN_WINDOW_TARGET = (4.0, 95.0)  # over seeds: the median seed's, with the window
TRACKING_SIGMAS = (0.0, 1.0, 2.0, 4.0)  # where tracking must be at least the PID's
LANDING_EPISODES = 4  # times the tracking cells' episodes: the landing targets are tight (1-5 % of failures)

# The grid's conditions in order: (task, sigma, window), the landing ones with their target (%).
LANDING_CONDITIONS = tuple((LANDING, s, 0, t) for s, t in LANDING_TARGETS.items()) + tuple(
    (LANDING, s, DEFAULT_WINDOW, t) for s, t in WINDOW_TARGETS.items())
TRACKING_CONDITIONS = tuple((TRACKING, s, 0) for s in TRACKING_SIGMAS)


def target_grid(env: UAVLanding, controller: Controller, key, episodes: int, mesh=None) -> jax.Array:
    """Landing success (fraction) in each of LANDING_CONDITIONS (LANDING_EPISODES * `episodes`
    episodes a trajectory) and TSR (fraction) in each of TRACKING_CONDITIONS (`episodes`), per
    trajectory of `env`: shape (conditions, trajectories), all in one rollout (jittable). The
    same `key` flies every controller on the same episodes."""
    num_t = len(env.trajectory_names)
    conditions = [c[:3] for c in LANDING_CONDITIONS] + list(TRACKING_CONDITIONS)
    counts = [LANDING_EPISODES * episodes] * len(LANDING_CONDITIONS) + [episodes] * len(TRACKING_CONDITIONS)
    column = lambda i, dtype: jnp.concatenate([jnp.full(num_t * n, c[i], dtype)  # noqa: E731
                                               for c, n in zip(conditions, counts)])
    task, sigma, window = column(0, jnp.int32), column(1, jnp.float32), column(2, jnp.int32)
    trajectory = jnp.concatenate([jnp.repeat(jnp.arange(num_t), n) for n in counts])
    key_rollout, key_window = jax.random.split(key)
    batch = episode_batch(env.params, trajectory, sigma, task, window,
                          jax.random.uniform(key_window, trajectory.shape))
    groups = tuple((t, n) for n in counts for t in range(num_t))
    score = episode_scores(env, controller, key_rollout, batch, groups, mesh)
    cells, start = [], 0
    for count in counts:
        cells.append(score[start:start + num_t * count].reshape(num_t, count).mean(-1))
        start += num_t * count
    return jnp.stack(cells)


def target_margins(grid, pid_grid) -> jax.Array:
    """Each target's margin as the share of its failure allowance left: (success - target) /
    (1 - target), 1 for a cell without a failure, negative where the target is missed; the
    tracking targets' allowance is what the PID leaves. Flat over (condition, trajectory)."""
    num_landing = len(LANDING_CONDITIONS)
    target = jnp.asarray([c[3] for c in LANDING_CONDITIONS], jnp.float32)[:, None] / 100.0
    pid_tsr = pid_grid[num_landing:]
    landing = (grid[:num_landing] - target) / (1.0 - target)
    tracking = (grid[num_landing:] - pid_tsr) / jnp.maximum(1.0 - pid_tsr, 1e-3)
    return jnp.concatenate([landing.ravel(), tracking.ravel()])


def target_score(margins) -> jax.Array:
    """More targets met first, then the widest worst margin: met + (worst clipped to [-1, 1] + 1) / 2.001."""
    return (margins >= 0).sum(-1) + (jnp.clip(margins.min(-1), -1.0, 1.0) + 1.0) / 2.001
