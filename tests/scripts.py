"""The command lines (train.py, eval.py, export.py at the repository's top, not a package), loaded
by path for the tests of their command-line contract: flags, one-line errors, exit codes and
output. What they do is the library's, and its tests drive the library."""

import importlib.util
import sys
from pathlib import Path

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
