"""The one validation helper (settings checks raise ValueError, which the CLIs print as one line),
and what the machine has to give."""

from pathlib import Path


def require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def available_memory() -> int | None:
    """Bytes of memory available to new allocations (Linux's MemAvailable; None elsewhere)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None
