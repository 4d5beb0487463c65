"""The benchmarks' bookkeeping, and that every one still starts (their figures are measured by
hand and printed, not asserted: docs/benchmarks.md)."""

import runpy
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from train_speed import summarize  # noqa: E402

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("path", BENCHMARKS, ids=lambda p: p.stem)
def test_every_benchmark_imports_and_parses_its_flags(path, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", [str(path), "--help"])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(path), run_name="__main__")
    assert exit_.value.code == 0 and capsys.readouterr().out.startswith("usage:")


@pytest.mark.parametrize("name, flags", [
    ("vehicle_robust", ["--policy", "pretrained/ddpg", "--episodes", "0"]),
    ("vehicle_robust", ["--policy", "pretrained/ddpg", "--rangefinder", "nan"]),
    ("vehicle_robust", ["--policy", "pretrained/ddpg", "--seed", "-1"]),
    ("vehicle_failures", ["--sigma", "nan"]), ("vehicle_failures", ["--sigma", "-1"]),
    ("export_parity", ["--episodes", "0"]), ("export_parity", ["--wind-speed", "-3"]),
    ("filter_choices", ["--sigmas", "nan"]), ("gym_throughput", ["--steps", "0"]),
    ("vehicle_rates", ["--episodes", "0"]),  # printed a table of NaN and exited 0
    ("sensing", ["--vehicle", "rotor"]), ("sensing", ["--episodes", "0"]), ("sensing", ["--camera-pad-radius", "-1"]),
])
def test_a_benchmarks_bad_number_is_one_line_before_it_runs(name, flags, capsys, monkeypatch):
    """Each of these was a traceback from deep in the run (a uint32 overflow, NaN to an integer, a zero-size
    reduction, a division by zero) or a table of NaN."""
    path = BENCHMARKS[[p.stem for p in BENCHMARKS].index(name)]
    monkeypatch.setattr(sys, "argv", [str(path), *flags])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(path), run_name="__main__")
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith(f"{name}.py: error:")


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


def test_every_sweep_row_sets_every_flag_its_sweep_varies():
    """A tuning row that left a swept flag to the registry's defaults would change meaning when
    the defaults move to the best row (they did): every row names the same flags."""
    from tune_baselines import SWEEPS

    for algo, rows in SWEEPS.items():
        names = [sorted(f.replace(".no-", ".") for f in flags if f.startswith("--")) for _, flags in rows]
        assert all(n == names[0] for n in names), algo
        assert len({name for name, _ in rows}) == len(rows), algo  # one run folder a row


def test_every_registered_algorithm_is_a_comparison_row():
    from comparison import ROWS

    from uavland_jax.agents.registry import ALGOS

    assert set(ROWS) == set(ALGOS)


def test_the_seeds_table_takes_the_median_seed_and_names_the_worst():
    from seeds import markdown, missed_targets, spread

    from uavland_jax.evaluation.cells import Cell, add

    results = {}
    for name, success, tsr in (("seed 0", 99.0, 96.0), ("seed 1", 94.0, 97.0), ("seed 2", 97.0, 98.0),
                               ("pid", 90.0, 96.5), ("pid-kf", 91.0, 95.0)):
        landing = dict(episodes=1000, success_rate=success, crash_rate=100.0 - success, timeout_rate=0.0)
        for section in ("landing_noise", "landing_intermittent"):
            add(results, Cell(section, name, "linear", 4.0, None, landing))
        add(results, Cell("noise", name, "linear", 4.0, None, dict(episodes=1000, tsr=tsr)))
    table = spread(results, 3)
    cell = table["landing_noise"]["linear"][4.0]
    assert cell["median"] == 97.0 and cell["worst"] == 94.0 and cell["median_seed"]["crash_rate"] == 3.0
    assert "| linear | 97.0 / 3.0 / 0.0 [94.0] |" in markdown(table, "landing_noise")
    assert "| linear | 97.0 [96.0] (96.5, 95.0) |" in markdown(table, "noise")
    missed = missed_targets(table)
    assert "landing, linear, sigma 4: worst seed 94.0 < 95" in missed
    assert "TSR, linear, sigma 4: worst seed 96.0 < pid 96.5" in missed
    assert "landing with the window, linear, sigma 4: median seed 97.0 < 95" not in missed
