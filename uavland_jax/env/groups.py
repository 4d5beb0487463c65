"""A batch of envs laid out by trajectory, so that each env computes its own trajectory only.

Under `jax.vmap`, the env's `lax.switch` over its trajectories becomes a select: every env computes
every trajectory of the mix (the four-trajectory mix cost about 30 % more than one trajectory).
A batch laid out as contiguous groups, one trajectory each, is stepped group by group instead,
each group by its own vmap with its trajectory fixed (`UAVLanding.step(..., trajectory=t)`).
The evaluator's batches are already trajectory-major; a training batch keeps each env slot on
its group's trajectory from episode to episode, the mix's proportions held across the batch.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

Groups = tuple[tuple[int, int], ...]  # (trajectory index, envs), in batch order


def even_groups(num_envs: int, num_trajectories: int) -> Groups:
    """`num_envs` slots in `num_trajectories` contiguous groups of sizes that differ by one at most."""
    bounds = [(t * num_envs) // num_trajectories for t in range(num_trajectories + 1)]
    return tuple((t, b - a) for t, (a, b) in enumerate(zip(bounds, bounds[1:])) if b > a)


def slot_trajectories(groups: Groups) -> np.ndarray:
    """The trajectory index of every slot of a batch laid out by `groups`."""
    return np.concatenate([np.full(size, t, np.int32) for t, size in groups])


def vmap_by_group(fn, groups: Groups | None):
    """`jax.vmap(fn)` over a batch laid out by `groups`, each group mapped by `fn(..., trajectory=t)`
    and the results concatenated in batch order; plain `jax.vmap(fn)` without groups."""
    if groups is None:
        return jax.vmap(fn)

    def mapped(*args):
        parts, start = [], 0
        for trajectory, size in groups:
            part = jax.tree.map(lambda x, a=start, b=start + size: x[a:b], args)
            parts.append(jax.vmap(functools.partial(fn, trajectory=trajectory))(*part))
            start += size
        return jax.tree.map(lambda *xs: jnp.concatenate(xs), *parts)

    return mapped
