"""The paper's 99.7 % confidence intervals (Appendix B): mean +- 3 standard errors for RMSE and
TSR, and Wilson score intervals with z = 3 for rates (landing success)."""

from __future__ import annotations

import numpy as np

Z = 3.0  # 99.7 % two-sided


def mean_interval(values, z: float = Z) -> tuple[float, float, float]:
    """(mean, low, high): mean +- z standard errors over episodes."""
    values = np.asarray(values, np.float64)
    mean = float(values.mean())
    se = float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else 0.0
    return mean, mean - z * se, mean + z * se


def wilson_interval(successes: int, n: int, z: float = Z) -> tuple[float, float]:
    """Wilson score interval of a binomial rate, as fractions in [0, 1]."""
    if n <= 0:
        raise ValueError("n must be positive")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)
