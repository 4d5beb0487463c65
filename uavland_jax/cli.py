"""Typed command lines (tyro) whose errors are one line and exit 2."""

from __future__ import annotations

import contextlib
import io
import re
import sys

import tyro

_BOX = re.compile(r"[│╭╮╰╯─]")


def one_line(message_box: str) -> str:
    """The message inside tyro's error box, on one line."""
    lines = [_BOX.sub("", line).strip() for line in message_box.splitlines()]
    lines = [line for line in lines if line]
    body = []
    for line in lines[1:]:  # lines[0] is the box title
        if line.startswith("For full helptext") or line.startswith("Argument helptext"):
            break
        body.append(line)
    return " ".join(" ".join(body).split()) or (lines[0] if lines else "invalid arguments")


def parse(config_class, argv=None, prog: str | None = None, default=None):
    """Parses argv into `config_class` (starting from `default`, an instance, if given; its
    docstring is the description); bad input prints 'error: ...' and exits with 2."""
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            return tyro.cli(config_class, args=argv, prog=prog, default=default)
    except SystemExit as exit_:
        if exit_.code in (0, None):
            raise
        print(f"error: {one_line(captured.getvalue())}", file=sys.stderr)
        raise SystemExit(2) from None


def fail(message: str, code: int = 2):
    """Prints one error line and exits."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(code)
