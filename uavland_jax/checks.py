"""The one validation helper: settings checks raise ValueError, which the CLIs print as one line."""


def require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)
