"""Metrics and protocols of the paper's evaluation: conditions flown by any controllers on the
same episodes (protocols.py), every table's numbers (suite.py), Fig. 10's comparison (compare.py)."""

from uavland_jax.evaluation.protocols import (
    Condition,
    Evaluator,
    landing_grid,
    landing_summary,
    task_grid,
    tracking_summary,
)
from uavland_jax.evaluation.suite import EvalSpec, evaluate

__all__ = ["Condition", "EvalSpec", "Evaluator", "evaluate", "landing_grid", "landing_summary", "task_grid",
           "tracking_summary"]
