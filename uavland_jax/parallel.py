"""Data parallelism over devices: the env, episode and minibatch axes split over a 1-D mesh.

Inside `jax.jit`, `shard_batch` marks an array's batch axis as split over the mesh; XLA's SPMD
partitioner then runs each device's share of every batched op and inserts the collectives, e.g.
the all-reduce that averages gradients computed from a split minibatch. Parameters stay
replicated, so one device and several compute the same numbers up to summation order.

Past one machine (distributed.py): every process calls `jax.distributed.initialize()` before
anything else; then `jax.devices()` lists the devices of all of them and the same mesh, and the
same program, span them.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "batch"


def make_mesh(num_devices: int | None = None) -> Mesh:
    """A 1-D mesh over the first `num_devices` of `jax.devices()` (all of them by default)."""
    devices = jax.devices()
    n = len(devices) if num_devices is None else num_devices
    if not 1 <= n <= len(devices):
        raise ValueError(f"cannot use {n} devices: JAX sees {len(devices)} (jax.devices())")
    if n != len(devices) and jax.process_count() > 1:
        raise ValueError(f"a run over several processes uses all their devices ({len(devices)}); leave --devices unset")
    return Mesh(np.asarray(devices[:n]), (AXIS,))


def require_divisible(size: int, mesh: Mesh | None, what: str) -> None:
    """ValueError unless `size` splits evenly over the mesh's devices."""
    if mesh is not None and size % mesh.size:
        raise ValueError(f"{what} ({size}) must be a multiple of the number of devices ({mesh.size})")


def shard_batch(tree, mesh: Mesh | None, axis: int = 0):
    """Constrains every leaf of `tree` (inside jit) to be split over `mesh` along `axis`.
    A no-op without a mesh or on one device, so single-device programs are unchanged."""
    if mesh is None or mesh.size == 1:
        return tree
    sharding = NamedSharding(mesh, PartitionSpec(*([None] * axis), AXIS))
    return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, sharding), tree)
