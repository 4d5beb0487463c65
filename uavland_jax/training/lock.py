"""An exclusive lock on a run folder, held for the whole run: a second process on the same
folder stops at once. The lock is an OS file lock (released when its holder dies, even by
kill -9) on run_dir/.lock, which names the holder's pid and host."""

from __future__ import annotations

import fcntl
import os
import socket
import sys
from pathlib import Path


class RunFolderLocked(Exception):
    """Another live process holds the run folder."""


class RunLock:
    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / ".lock"
        self._file = None

    def __enter__(self) -> "RunLock":
        self._file = open(self.path, "a+")
        try:
            fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._file.seek(0)
            holder = self._file.read().strip() or "another process"
            self._file.close()
            raise RunFolderLocked(f"{self.path.parent} is in use by {holder}; wait for it or choose another --run-dir")
        self._file.seek(0)
        previous = self._file.read().strip()
        if previous:  # its holder died without releasing it (the lock itself went with the process)
            print(f"warning: took over the lock of {previous}, which is no longer running", file=sys.stderr)
        self._file.seek(0)
        self._file.truncate()
        self._file.write(f"pid {os.getpid()} on {socket.gethostname()}")
        self._file.flush()
        return self

    def __exit__(self, *exc) -> None:
        self._file.truncate(0)
        self._file.close()  # releases the lock
