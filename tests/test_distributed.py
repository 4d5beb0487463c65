"""train.py over two processes (jax.distributed, gloo collectives on CPU), each with one device:
the same run as one process with two devices, process 0 alone writing the run folder, resumable."""

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

from conftest import TINY
from uavland_jax import distributed
from uavland_jax.training.checkpoint import latest_step, newest_intact, steps
from uavland_jax.training.load import load_training

ROOT = Path(__file__).resolve().parents[1]
# 264 updates in the run; evaluated and saved only where a run stops (the end, a time budget). The
# time-based checkpoint interval is set far beyond any run's length: the checkpoints the test counts
# must not depend on how loaded the machine is. The mean keep rule: one evaluation program for each
# process to compile, not the targets rule's two (which actor is kept is not what these tests check).
FLAGS = TINY + ["--updates-per-step", "8", "--eval-every", "4", "--checkpoint-every", "4",
                "--checkpoint-every-s", "1e9", "--keep", "mean"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


CACHE = jax.config.jax_compilation_cache_dir  # conftest's: the resumed processes reuse the first ones' programs


def launch(args, devices=1, tmp=None):
    """train.py in a process of its own (`tmp`: its temporary folder, where a worker's log goes)."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}",
               JAX_COMPILATION_CACHE_DIR=CACHE, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0.5",
               **({"TMPDIR": str(tmp)} if tmp else {}))
    return subprocess.Popen([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def two_processes(args, extra=((), ()), tmp=None):
    port = free_port()
    return [launch(args + ["--coordinator", f"localhost:{port}", "--num-processes", "2", "--process-id", str(i),
                           *extra[i]], tmp=tmp) for i in range(2)]


def own_lines(text):
    """The lines that are not gloo's (it reports its connections on stdout)."""
    return [line for line in text.splitlines() if not line.startswith("[Gloo]")]


def finish(process):
    out, err = process.communicate(timeout=300)
    return process.returncode, out, err


@pytest.mark.nightly
def test_two_processes_train_as_one_process_with_two_devices(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    # The two-process run stops after its first epoch (a time budget), then resumes: its state then
    # comes from process 0's checkpoint, broadcast.
    jobs = [launch(FLAGS + ["--run-dir", str(one)], devices=2)]
    jobs += two_processes(FLAGS + ["--run-dir", str(two), "--time-budget", "1e-9"])
    results = [finish(job) for job in jobs]
    assert [rc for rc, _, _ in results] == [0, 0, 0], [err[-2000:] for _, _, err in results]
    assert latest_step(two / "checkpoints") == 80
    # Process 0 alone shows and writes the run: process 1 prints nothing, metrics.jsonl has each epoch once.
    assert "final checkpoint" in results[1][1] and own_lines(results[2][1]) == []

    results = [finish(job) for job in two_processes(["--run-dir", str(two), "--resume"])]
    assert [rc for rc, _, _ in results] == [0, 0], [err[-2000:] for _, _, err in results]
    assert steps(two / "checkpoints") == [320, 80]
    assert len((two / "metrics.jsonl").read_text().splitlines()) == 4  # one record an epoch, written once

    (_, a, _, _), (_, b, _, _) = load_training(one), load_training(two)
    assert int(a.agent.updates[0]) == int(b.agent.updates[0]) >= 200
    for x, y in zip(jax.tree.leaves(a.agent), jax.tree.leaves(b.agent)):
        np.testing.assert_allclose(np.asarray(y, np.float64), np.asarray(x, np.float64), rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(b.runner.env_state.pipeline_state.uav_pos, a.runner.env_state.pipeline_state.uav_pos,
                               rtol=1e-6, atol=1e-6)


def native_free(err: str) -> list[str]:
    """The error lines of a process's stderr, which holds no traceback and no native stack."""
    assert "Traceback" not in err and "Check failure" not in err and " @ 0x" not in err, err[-3000:]
    return [line for line in err.splitlines() if line.startswith("error:")]


@pytest.mark.slow
def test_a_process_whose_peers_never_start_stops_in_one_line(tmp_path):
    start = time.monotonic()
    job = launch(TINY + ["--run-dir", str(tmp_path / "run"), "--coordinator", f"localhost:{free_port()}",
                         "--num-processes", "2", "--process-id", "0", "--peer-timeout-s", "5"], tmp=tmp_path)
    rc, _, err = finish(job)
    (line,) = native_free(err)
    assert rc == 1 and "cannot join the run's other processes within 5 s" in line, err[-2000:]
    log = Path(line.rsplit("its log: ", 1)[1])
    assert log.parent == tmp_path and "DEADLINE_EXCEEDED" in log.read_text()  # the native report, where the line says
    assert time.monotonic() - start < 120  # 5 s, after two interpreters' start-up (not a speed test: a bound)
    assert not (tmp_path / "run").exists()


@pytest.mark.nightly
@pytest.mark.parametrize("victim", [0, 1])
def test_a_process_that_loses_its_peer_mid_run_stops_in_one_line(victim, tmp_path):
    """kill -9 of one process of a training run: the other ends within seconds, one error line, exit 1;
    the checkpoint written before is intact."""
    run = tmp_path / "run"
    jobs = two_processes(FLAGS + ["--run-dir", str(run), "--total-steps", "100000", "--peer-timeout-s", "30"],
                         tmp=tmp_path)
    deadline = time.monotonic() + 240
    while newest_intact(run / "checkpoints")[0] is None and time.monotonic() < deadline:  # a checkpoint is written
        time.sleep(0.5)
    jobs[victim].kill()
    killed = time.monotonic()
    rc, _, err = finish(jobs[1 - victim])
    (line,) = native_free(err)
    assert rc == 1 and f"process {1 - victim} " in line, err[-2000:]
    assert time.monotonic() - killed < 60  # within the 30 s heartbeat at most; a closed connection is seen at once
    assert newest_intact(run / "checkpoints")[0] is not None


@pytest.mark.slow
def test_processes_with_different_flags_all_stop(tmp_path):
    jobs = two_processes(TINY + ["--run-dir", str(tmp_path / "run")], extra=((), ("--seed", "1")))
    for rc, _, err in map(finish, jobs):
        lines = [line for line in err.splitlines() if line.startswith("error:")]
        assert rc == 2 and lines == ["error: the processes were given different settings; give every process "
                                     "the same flags"], err[-2000:]
    assert latest_step(tmp_path / "run" / "checkpoints") is None


def test_process_settings_from_flags_and_environment(monkeypatch):
    assert distributed.settings(None, None, None) == (None, 1, 0)
    monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "host0:1234")
    monkeypatch.setenv("JAX_NUM_PROCESSES", "4")
    monkeypatch.setenv("JAX_PROCESS_ID", "3")
    assert distributed.settings(None, None, None) == ("host0:1234", 4, 3)
    assert distributed.settings("h:1", None, 1) == ("h:1", 4, 1)  # a flag wins over its variable
    monkeypatch.setenv("JAX_PROCESS_ID", "x")
    with pytest.raises(ValueError, match="JAX_PROCESS_ID must be an integer"):
        distributed.settings(None, None, None)
