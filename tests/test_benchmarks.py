"""The benchmark's bookkeeping (the figures themselves are printed, not asserted)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from train_speed import summarize  # noqa: E402


def test_time_to_target_and_startup_estimate():
    landing = [0.1, 0.5, 0.95, 0.97]
    evals = [dict(step=s, train_s=5.0 + 0.01 * s, landing={"a": rate, "b": 0.99})
             for s, rate in zip((100, 200, 300, 400), landing)]
    r = summarize(dict(evals=evals, eval_every_steps=100))
    assert r["time_to_target_s"] == pytest.approx(8.0) and r["steps_to_target"] == 300
    assert r["startup_s"] == pytest.approx(5.0)
    assert r["last_landing"] == {"a": 0.97, "b": 0.99}


def test_a_run_that_never_reaches_the_target():
    evals = [dict(step=s, train_s=0.01 * s, landing={"a": 0.5}) for s in (100, 200)]
    r = summarize(dict(evals=evals, eval_every_steps=100))
    assert r["time_to_target_s"] is None and r["startup_s"] is None and r["train_s"] == pytest.approx(2.0)
