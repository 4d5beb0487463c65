"""The command lines (train.py, eval.py, export.py at the repository's top, not a package), for
the tests of their contract: flags, one-line errors, exit codes and output. Loaded by path, they
run in the test's process; `run` starts one as a user does. What they do is the library's, and
its tests drive the library: only the tests of that contract (test_cli_*.py, test_docs.py) load
them."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load(name: str):
    """The script `name`.py as a module, loaded once."""
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


train_script, eval_script, export_script = load("train"), load("eval"), load("export")


def run(script: str, *argv: str) -> subprocess.CompletedProcess:
    """`python script argv` in a process of its own, from the repository's top (the tests' compiled
    programs shared through their cache)."""
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=os.environ["UAVLAND_JAX_TEST_XLA_CACHE"])
    return subprocess.run([sys.executable, script, *argv], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)


def error_lines(capsys) -> list[str]:
    """The `error:` lines of what the script wrote to stderr, which holds no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return [line for line in err.splitlines() if line.startswith("error:")]


def error_line(capsys) -> str:
    """The one `error: ...` line of what the script wrote to stderr."""
    lines = error_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    return lines[0]


def exits(code, main, argv):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == code
