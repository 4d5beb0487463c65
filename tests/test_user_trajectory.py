"""A user's trajectory from the command line (--trajectory-module): trained on, recorded in the run,
evaluated by name, and one error line when the module is missing or broken."""

import json
import shutil
from pathlib import Path

import pytest

from conftest import TINY
from scripts import eval_script, train_script
from uavland_jax.control.pid import gains_table
from uavland_jax.env import trajectories

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "figure_eight.py"


def one_error(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.slow
def test_a_trajectory_module_is_trained_on_recorded_and_found_again(tmp_path, capsys, monkeypatch):
    module = tmp_path / "my_eight.py"
    shutil.copy(EXAMPLE, module)
    run = tmp_path / "run"
    tiny = [a for a in TINY if a not in ("--trajectory", "linear")]
    argv = tiny + ["--trajectory-module", str(module), "--trajectory", "figure8", "--run-dir", str(run)]
    assert train_script.main(argv) == 0
    meta = json.loads(next((run / "checkpoints").glob("*/meta/metadata")).read_text())
    assert meta["args"]["env"]["trajectory_module"] == [str(module.resolve())]
    assert "figure8" in (run / "metrics.jsonl").read_text()  # the in-training evaluation flew it
    # eval.py imports the run's module itself; the PIDs fly Table A1's random1 row on it.
    out = tmp_path / "out"
    argv = ["--checkpoint", str(run), "--trajectories", "figure8", "--episodes", "2", "--sigmas", "0",
            "--pid-row", "random1", "--out", str(out)]
    assert eval_script.main(argv) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["meta"]["trajectories"] == ["figure8"] and set(results["landing"]["policy"]) == {"figure8"}
    module.unlink()  # the run's module has gone (in a new process: this one has imported it): one line naming it
    monkeypatch.setattr(trajectories, "_LOADED", set())
    with pytest.raises(SystemExit) as exit_:
        eval_script.main(["--checkpoint", str(run), "--episodes", "2"])
    assert exit_.value.code == 2 and "my_eight.py not found" in one_error(capsys)


def test_a_missing_or_broken_trajectory_module_is_one_error_line(tmp_path, capsys):
    broken = tmp_path / "broken.py"
    broken.write_text("from uavland_jax import register_trajectory\nregister_trajectory('bad', len, len)\n")
    raising = tmp_path / "raising.py"
    raising.write_text("raise RuntimeError('no such platform')\n")
    exiting = tmp_path / "exiting.py"
    exiting.write_text("import sys\nsys.exit(0)\n")
    interrupted = tmp_path / "interrupted.py"
    interrupted.write_text("raise SystemExit('stop here')\n")
    cases = [(train_script.main, ["--trajectory-module", str(tmp_path / "nope.py"), "--run-dir", str(tmp_path / "r")],
              "nope.py not found"),
             (train_script.main, ["--trajectory-module", "no_such_module_here", "--run-dir", str(tmp_path / "r")],
              "no_such_module_here not found"),
             (eval_script.main, ["--controller", "pid", "--trajectory-module", str(broken)], "broken.py failed"),
             (eval_script.main, ["--controller", "pid", "--trajectory-module", str(raising)], "RuntimeError: no such"),
             (eval_script.main, ["--controller", "pid", "--trajectory-module", str(exiting)],
              "exiting.py failed: SystemExit"),
             (train_script.main, ["--trajectory-module", str(interrupted), "--run-dir", str(tmp_path / "r")],
              "interrupted.py failed: SystemExit: stop here"),
             (train_script.main, ["--trajectory", "spiral", "--run-dir", str(tmp_path / "r")], "--trajectory-module")]
    for main, argv, expected in cases:
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2 and expected in one_error(capsys), argv
    assert not (tmp_path / "r").exists()


def test_the_pids_row_for_other_trajectories_is_chosen_and_checked():
    linear, other = gains_table(("linear", "figure8")), gains_table(("linear", "figure8"), "random1")
    assert float(linear.kp[1]) == float(linear.kp[0]) == 5.0 and float(other.kp[1]) == 2.5
    with pytest.raises(ValueError, match="Table A1"):
        gains_table(("figure8",), "figure8")
