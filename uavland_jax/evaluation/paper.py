"""The paper's published numbers (MORSE), from paper_results.json beside this file."""

from __future__ import annotations

import functools
import json
from pathlib import Path


@functools.cache
def paper_results() -> dict:
    return json.loads((Path(__file__).with_name("paper_results.json")).read_text())

