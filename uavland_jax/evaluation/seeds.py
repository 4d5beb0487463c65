"""A cell over seeds: the unit of a result that depends on training is a distribution over seeds,
reported by its median and its worst seed."""

from __future__ import annotations

import statistics


def over_seeds(summaries: list[dict], metric: str = "success_rate") -> dict:
    """Every seed's `metric`, their median and worst, and the median seed's summary (the lower of
    the two middle seeds of an even count), so its crash and timeout are one seed's, not a blend."""
    values = [summary[metric] for summary in summaries]
    middle = sorted(range(len(values)), key=values.__getitem__)[(len(values) - 1) // 2]
    return dict(seeds=values, median=statistics.median(values), worst=min(values), median_seed=summaries[middle])
