"""A process of a run over several processes that ends in one line, whatever ends it.

XLA's coordination service ends a process natively when it cannot reach its peers in time or
loses one (an abort: a C++ stack on stderr, exit status 134); no Python handler runs. So train.py,
given several processes, runs its work in a child process (the worker) and waits beside it (the
supervisor). The worker's native stderr goes to a log file, its Python output to the terminal as
before; when the worker ends natively, the supervisor says why in one `error:` line naming the log
and exits 1. The worker dies with its supervisor (Linux's parent-death signal), so killing the
process that was started kills the run's process.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path
from typing import NoReturn

from uavland_jax.checks import first_line

WORKER_LOG = "UAVLAND_JAX_WORKER_LOG"  # set in the worker's environment: where its native output goes
JOINED = "uavland_jax: joined the run's processes"  # written into the log once they have
OWN_EXITS = (0, 1, 2)  # the worker's own outcomes, its lines already printed
PR_SET_PDEATHSIG = 1


def is_worker() -> bool:
    return WORKER_LOG in os.environ


def supervise(argv: list[str], processes: tuple, timeout_s: float) -> int:
    """Runs `argv` (this script and its flags) again as the worker, for `processes` (coordinator,
    number, this one's id), and returns its exit status, or 1 with one error line if it ended natively."""
    coordinator, _, process_id = processes
    fd, log = tempfile.mkstemp(prefix=f"uavland-train-process{process_id}-", suffix=".log")
    os.close(fd)
    worker = subprocess.Popen([sys.executable, *argv], env=dict(os.environ, **{WORKER_LOG: log}))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the terminal's Ctrl-C reaches the worker itself
    signal.signal(signal.SIGTERM, lambda *_: worker.terminate())
    code = worker.wait()
    written = Path(log).read_text(errors="replace")
    if code in OWN_EXITS or -code in (signal.SIGINT, signal.SIGTERM):  # its own end, or stopped on request
        if "Traceback" not in written:  # kept only where the worker's error line names it (stop)
            Path(log).unlink(missing_ok=True)
        return code if code >= 0 else 128 - code
    joined = JOINED in written
    why = ("lost contact with the run's other processes (one of them stopped, or cannot be reached)" if joined else
           f"cannot join the run's other processes within {timeout_s:g} s (is every process started, and "
           f"{coordinator} reachable?)")
    ended = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
    print(f"error: process {process_id} {why}; it ended natively ({ended}), its log: {log}", file=sys.stderr)
    return 1


def become_worker() -> None:
    """In the worker, first: native output (file descriptor 2) into the log, Python's stderr still
    on the terminal; the worker dies with its supervisor. Nothing in a process of its own."""
    if not is_worker():
        return
    sys.stderr.flush()
    sys.stderr = os.fdopen(os.dup(2), "w", buffering=1)
    log = os.open(os.environ[WORKER_LOG], os.O_WRONLY | os.O_APPEND)
    os.dup2(log, 2)
    os.close(log)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def joined() -> None:
    """Tells the supervisor (through the log) that the processes have joined."""
    if is_worker():
        os.write(2, f"{JOINED}\n".encode())


def stop(error: BaseException, process_id: int, kept: str) -> NoReturn:
    """Ends the worker at once on an exception: its traceback into the log, one error line (with
    `kept`, where the run can be continued from, on process 0), exit 1. (JAX's exit handlers
    would wait at a shutdown barrier for the peers, then abort.)"""
    traceback.print_exception(error, file=sys.__stderr__)
    sys.__stderr__.flush()
    where = f", {kept}" if process_id == 0 else ""
    print(f"error: process {process_id} stopped: {first_line(error)}; every process of the run stops{where} (its "
          f"traceback: {os.environ[WORKER_LOG]})", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(1)
