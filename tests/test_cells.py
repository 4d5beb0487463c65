"""results.json's cells as rows: written by `add`, read back by `cells`, `lines` and `summary` in
the nesting and order results.json has always had."""

import json

from uavland_jax.evaluation.cells import Cell, add, cells, lines, summary
from uavland_jax.evaluation.seeds import over_seeds


def s(n: int) -> dict:
    return {"success_rate": float(n), "episodes": 10}


def test_cells_round_trip_through_the_nesting_of_results_json():
    written = [Cell("landing", "pid", "linear", None, None, s(1)),
               Cell("landing_noise", "pid", "linear", 2.0, None, s(2)),
               Cell("landing_noise", "pid", "circular", 0.0, None, s(3)),
               Cell("landing_noise", "pid", "linear", 0.0, None, s(4)),
               Cell("landing_wind", "policy", "random2", 2.0, "4.0", s(5))]
    results = {}
    for cell in written:
        add(results, cell)
    assert json.loads(json.dumps(results)) == {
        "landing": {"pid": {"linear": s(1)}},
        "landing_noise": {"pid": {"linear": {"2.0": s(2), "0.0": s(4)}, "circular": {"0.0": s(3)}}},
        "landing_wind": {"policy": {"random2": {"2.0": {"4.0": s(5)}}}}}
    for section in results:
        assert sorted(cells(results, section), key=repr) == sorted((c for c in written if c.section == section),
                                                                   key=repr)
    assert summary(results, "landing_noise", "pid", "linear", 2) == s(2)
    assert summary(results, "landing_wind", "policy", "random2", 2.0, "4.0") == s(5)
    by_line = lines(results, "landing_noise")
    assert list(by_line) == [("pid", "linear"), ("pid", "circular")]  # the order written
    assert [c.sigma for c in by_line["pid", "linear"]] == [0.0, 2.0]  # each line by sigma


def test_error_bars_are_never_negative_where_an_interval_ends_a_rounding_short():
    from uavland_jax.evaluation.plots import rate_errors

    full = {"success_rate": 100.0, "ci_low": 69.0, "ci_high": 100.0 - 1e-12}  # as Wilson's bound can round
    assert rate_errors([full, {"success_rate": 50.0, "ci_low": 40.0, "ci_high": 60.0}]) == [[31.0, 10.0], [0.0, 10.0]]


def test_a_cell_over_seeds_is_its_median_seed_and_its_worst():
    four = [s(97), s(94), s(99), s(96)]
    cell = over_seeds(four)
    assert cell["seeds"] == [97.0, 94.0, 99.0, 96.0] and cell["worst"] == 94.0 and cell["median"] == 96.5
    assert cell["median_seed"] is four[3]  # the lower of the two middle seeds: one seed's numbers, not a blend
    assert over_seeds([s(5)])["median_seed"]["success_rate"] == over_seeds([s(5)])["worst"] == 5.0
