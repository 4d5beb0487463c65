"""kill -9 at random moments of a short run with time-based checkpoints, then --resume to the
end: the final parameters equal an uninterrupted run's. Nightly (seven processes start, 2-3
minutes on 2 cores): `python -m pytest -m nightly`."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

from uavland_jax.training.load import load_training

ROOT = Path(__file__).resolve().parents[1]
RUN = ["--num-envs", "8", "--steps-per-epoch", "10", "--total-steps", "16000", "--eval-every", "10",
       "--eval-episodes", "2", "--buffer-size", "2000", "--batch-size", "32", "--warmup", "64",
       "--updates-per-step", "2", "--trajectory", "linear", "--checkpoint-every", "100000",
       "--checkpoint-every-s", "0.2", "--keep", "mean",  # one evaluation program to compile (keep.py)
       "--algo", "ddpg"]  # one vehicle to compile
KILLS = 5


def records(run_dir: Path) -> int:
    path = run_dir / "metrics.jsonl"
    return len(path.read_text().splitlines()) if path.exists() else 0


def start(args, env):
    return subprocess.Popen([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


@pytest.mark.nightly
def test_killed_and_resumed_runs_end_where_an_uninterrupted_one_does(tmp_path):
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "xla_cache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    assert start(RUN + ["--run-dir", str(whole)], env).wait(timeout=300) == 0
    rng, kills = np.random.default_rng(0), 0
    args = RUN + ["--run-dir", str(killed)]
    while kills < KILLS:
        process = start(args, env)
        seen = records(killed)
        while records(killed) <= seen and process.poll() is None:  # wait until it trains
            time.sleep(0.02)
        if process.poll() is not None:
            pytest.fail(f"the run ended before kill {kills + 1}: {process.stderr.read()}")
        time.sleep(rng.uniform(0.0, 1.0))  # a random moment of training, saving or evaluating
        process.send_signal(signal.SIGKILL)
        process.wait()
        kills += 1
        args = ["--run-dir", str(killed), "--resume"]
    finish = start(args, env)
    assert finish.wait(timeout=300) == 0, finish.stderr.read()
    for a, b in zip(jax.tree.leaves(load_training(whole)[1].agent), jax.tree.leaves(load_training(killed)[1].agent)):
        np.testing.assert_array_equal(a, b)
    steps = [json.loads(line)["env_steps"] for line in (killed / "metrics.jsonl").read_text().splitlines()]
    assert steps == sorted(set(steps)) and steps[-1] == 16000  # each epoch once, in order
