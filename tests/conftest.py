"""Shared fixtures: one tiny training run for every test that needs a checkpoint (all on one
xdist worker), the test tiers, and JAX's persistent compilation cache in a temporary folder, so
programs that several tests build anew (the tiny runs, the evaluators) compile once a run."""

import os
import shutil
import tempfile
from pathlib import Path

import jax
import pytest

import uavland_jax  # noqa: F401  (registers "uav_landing" with Brax)
from uavland_jax.cli import parse
from uavland_jax.training import TrainArgs, build, fit, run_dir_saver
from uavland_jax.training.log import RunLog
from uavland_jax.training.loop import FINISHED

# One cache for the whole run: the process that starts the xdist workers makes it and they inherit
# its name, so a program one worker compiled is read by the other; that process removes it at the
# end. A cache named beforehand (.ci/run's, shared by its two runs of pytest) is its namer's to remove.
_OWN_CACHE = "UAVLAND_JAX_TEST_XLA_CACHE" not in os.environ
if _OWN_CACHE:
    os.environ["UAVLAND_JAX_TEST_XLA_CACHE"] = tempfile.mkdtemp(prefix="uavland_jax_xla_cache_")
_CACHE = Path(os.environ["UAVLAND_JAX_TEST_XLA_CACHE"])
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

# train.py's smallest run that still checkpoints, evaluates and updates: 4 epochs of 80 env steps, of the default
# algorithm; TINY, of the paper's hybrid on the point mass alone (one vehicle: the cheapest to compile).
TINY_DEFAULT = ["--num-envs", "8", "--steps-per-epoch", "10", "--total-steps", "320", "--eval-every", "2",
                "--checkpoint-every", "1", "--eval-episodes", "2", "--buffer-size", "1000", "--batch-size", "32",
                "--warmup", "64", "--updates-per-step", "2", "--trajectory", "linear"]
TINY = TINY_DEFAULT + ["--algo", "ddpg"]


def pytest_sessionfinish(session):
    if _OWN_CACHE and not hasattr(session.config, "workerinput"):  # not a worker: the process that made it
        shutil.rmtree(_CACHE, ignore_errors=True)


@pytest.fixture
def key():
    return jax.random.key(0)


@pytest.hookimpl(tryfirst=True)  # before -m selects by these marks
def pytest_collection_modifyitems(items):
    """Every test of the tiny run goes to one xdist worker (--dist loadgroup), which trains it once;
    a test marked neither integration, slow nor nightly is a unit test (`-m unit` runs those alone)."""
    for item in items:
        if "tiny_run" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("tiny_run"))
        if not any(item.get_closest_marker(tier) for tier in ("integration", "slow", "nightly")):
            item.add_marker(pytest.mark.unit)


def tiny_args(run_dir, *flags) -> TrainArgs:
    """The TINY run's settings, as train.py parses its flags."""
    return parse(TrainArgs, [*TINY, "--run-dir", str(run_dir), *flags])


def train_run(args: TrainArgs):
    """What train.py writes for `args`, through the library: the checkpoints and metrics.jsonl."""
    trainer, eval_env = build(args)
    args.run_dir.mkdir(parents=True, exist_ok=True)
    log = RunLog(args.run_dir)
    result = fit(trainer, eval_env, args, save=run_dir_saver(args, trainer),
                 on_record=lambda record, _: log.write(record))
    log.close()
    return result


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A finished TINY run's folder (read it, do not write into it: copy it first)."""
    run = tmp_path_factory.mktemp("tiny") / "run"
    assert train_run(tiny_args(run)).stopped == FINISHED
    return run
