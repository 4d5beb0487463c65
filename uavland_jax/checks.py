"""The validation helpers (settings checks raise ValueError, which the CLIs print as one line),
and checks of what the machine has to give: memory, a writable folder, disk space."""

import shutil
from pathlib import Path


def require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def nonnegative(value: float) -> bool:
    """Finite and >= 0 (a comparison alone lets NaN or infinity through one side or the other)."""
    return 0 <= value < float("inf")


def positive(value: float) -> bool:
    """Finite and > 0."""
    return 0 < value < float("inf")


def first_line(error: BaseException) -> str:
    """An exception in one line: its type and the first line of its message (for an error line
    about code that is not ours: a library's, a user's module)."""
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}"


def available_memory() -> int | None:
    """Bytes of memory available to new allocations (Linux's MemAvailable; None elsewhere)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def require_memory(need: float, what: str) -> None:
    """ValueError if `need` bytes exceed the memory available now (`what` names who needs them)."""
    available = available_memory()
    require(available is None or need <= available, f"{what} needs about {need / 1e9:.2f} GB of memory, more than "
            f"the {(available or 0) / 1e9:.2f} GB available")


def require_room(folder: Path, need: float, what: str) -> None:
    """Creates `folder`; ValueError unless a file can be written into it and `need` bytes are free
    there (`what` names what will be written)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        probe.write_text("")
        probe.unlink()
        free = shutil.disk_usage(folder).free
    except OSError as error:
        raise ValueError(f"cannot write into {folder}: {error.strerror or error}") from None
    require(free >= need, f"{folder} has {free / 1e9:.2f} GB free; {what} need about {need / 1e9:.2f} GB")
