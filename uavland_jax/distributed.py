"""Training over several processes (hosts) with JAX's multi-controller runtime, `jax.distributed`.

Every process runs the same program on its own devices; `jax.devices()` then lists the devices
of all of them, and parallel.py's mesh spans them: each process steps its share of the envs and
computes its share of every minibatch, and XLA all-reduces the gradients across processes (on
CPU through gloo, on GPU through NCCL). The networks and the replay buffer are replicated.
Process 0 alone touches the run folder (lock, log, checkpoints); the others receive what it reads
(a resumed state) and agree with it on every decision that depends on its clock.
"""

from __future__ import annotations

import hashlib
import json
import os

import jax
import numpy as np
from jax.experimental import multihost_utils

from uavland_jax.checks import first_line

# The standard variables; a flag wins over its variable.
ENV_VARS = {"coordinator": "JAX_COORDINATOR_ADDRESS", "num_processes": "JAX_NUM_PROCESSES",
            "process_id": "JAX_PROCESS_ID"}


def settings(coordinator: str | None, num_processes: int | None, process_id: int | None,
             peer_timeout_s: float = 60) -> tuple:
    """(coordinator, num_processes, process_id) from the flags, else the environment; ValueError if
    they do not describe a run of several processes or one."""
    if not 1 <= peer_timeout_s < float("inf"):
        raise ValueError(f"--peer-timeout-s must be at least 1 second, got {peer_timeout_s}")
    given = dict(coordinator=coordinator, num_processes=num_processes, process_id=process_id)
    for name, var in ENV_VARS.items():
        if given[name] is None and os.environ.get(var):
            value = os.environ[var]
            try:
                given[name] = value if name == "coordinator" else int(value)
            except ValueError:
                raise ValueError(f"{var} must be an integer, got {value!r}") from None
    coordinator, num_processes, process_id = given.values()
    if num_processes in (None, 1):
        if process_id not in (None, 0):
            raise ValueError(f"--process-id {process_id} needs --num-processes above it")
        return None, 1, 0
    if num_processes < 1:
        raise ValueError(f"--num-processes must be positive, got {num_processes}")
    if coordinator is None:
        raise ValueError("a run of several processes needs --coordinator HOST:PORT (process 0's address)")
    if process_id is None or not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id must be in [0, {num_processes}) for --num-processes {num_processes}, "
                         f"got {process_id}")
    return coordinator, num_processes, process_id


def initialize(coordinator: str | None, num_processes: int, process_id: int, timeout_s: float = 60) -> None:
    """Joins the run's other processes (a no-op for one process). Call before any JAX computation.
    A process waits `timeout_s` for the others to join, and as long for a silent one (its heartbeat);
    ValueError where jax.distributed raises (on a timeout it ends the process natively: supervisor.py)."""
    if num_processes == 1:
        return
    jax.config.update("jax_cpu_collectives_implementation", "gloo")  # cross-process collectives on CPU
    seconds = max(1, round(timeout_s))
    try:
        jax.distributed.initialize(coordinator, num_processes, process_id, initialization_timeout=seconds,
                                   heartbeat_timeout_seconds=seconds)
    except Exception as error:  # jax.distributed's own, where it raises rather than aborts (a malformed address)
        raise ValueError(f"cannot join the run's other processes: {first_line(error)}") from None


def is_primary() -> bool:
    return jax.process_index() == 0


def multi_process() -> bool:
    return jax.process_count() > 1


def to_host(tree):
    """Every leaf as one NumPy array on every process (a collective where a leaf is split across
    processes: every process must call it)."""
    if not multi_process():
        return jax.device_get(tree)
    def one(x):
        if not isinstance(x, jax.Array) or x.is_fully_addressable:
            return np.asarray(x)
        if x.is_fully_replicated:
            return np.asarray(x.addressable_data(0))
        return np.asarray(multihost_utils.process_allgather(x, tiled=True))

    return jax.tree.map(one, tree)


def from_primary(tree):
    """Process 0's `tree` (NumPy leaves) on every process; the others pass one of the same shapes."""
    if not multi_process():
        return tree
    return jax.tree.map(np.asarray, multihost_utils.broadcast_one_to_all(tree))


def decide(flag: bool) -> bool:
    """Process 0's `flag` on every process (for decisions that depend on its clock or its disk)."""
    return bool(from_primary(np.asarray(flag, np.int32)))


def json_from_primary(obj) -> object:
    """Process 0's JSON-able `obj` on every process (the others pass None)."""
    if not multi_process():
        return obj
    data = np.frombuffer(json.dumps(obj).encode(), np.uint8) if is_primary() else np.zeros(0, np.uint8)
    size = int(from_primary(np.asarray(data.size, np.int64)))
    data = from_primary(data if is_primary() else np.zeros(size, np.uint8))
    return json.loads(data.tobytes().decode())


_agreed = False  # whether this process has taken part in `agree`


def agree(ok: bool, digest: str = "") -> str | None:
    """Every process's readiness and settings (`digest`) compared: None if all are ready with the
    same settings, else why not (the same on every process). Every process calls it once, before
    any other collective of the run, so that one that stops on bad input stops the others too."""
    global _agreed
    if not multi_process() or _agreed:
        return None
    _agreed = True
    word = int(hashlib.sha256(digest.encode()).hexdigest()[:7], 16)
    rows = np.asarray(multihost_utils.process_allgather(np.asarray([int(ok), word], np.int64)))
    failed = [i for i, (ready, _) in enumerate(rows) if not ready]
    if failed:
        return f"process {failed[0]} stopped before training (see its error); every process stops"
    if len(set(rows[:, 1].tolist())) > 1:
        return "the processes were given different settings; give every process the same flags"
    return None


def stop_before_start() -> None:
    """Tells the other processes that this one stops, if it has not yet agreed to start."""
    if multi_process() and not _agreed:
        agree(False)
