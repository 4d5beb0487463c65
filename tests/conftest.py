"""Shared fixtures: one tiny training run for every test that needs a checkpoint (all on one
xdist worker), and JAX's persistent compilation cache in a temporary folder, so programs that
several tests build anew (the tiny runs, the evaluators) compile once per worker."""

import tempfile

import jax
import pytest

import uavland_jax  # noqa: F401  (registers "uav_landing" with Brax)

_CACHE = tempfile.TemporaryDirectory(prefix="uavland_jax_xla_cache_")
jax.config.update("jax_compilation_cache_dir", _CACHE.name)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

# train.py's smallest run that still checkpoints, evaluates and updates: 4 epochs of 80 env steps.
TINY = ["--num-envs", "8", "--steps-per-epoch", "10", "--total-steps", "320", "--eval-every", "2",
        "--checkpoint-every", "1", "--eval-episodes", "2", "--buffer-size", "1000", "--batch-size", "32",
        "--warmup", "64", "--updates-per-step", "2", "--trajectory", "linear"]


@pytest.fixture
def key():
    return jax.random.key(0)


def pytest_collection_modifyitems(items):
    """Every test of the tiny run goes to one xdist worker (--dist loadgroup), which trains it once."""
    for item in items:
        if "tiny_run" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("tiny_run"))


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A finished TINY run's folder (read it, do not write into it: copy it first)."""
    import train as train_script

    run = tmp_path_factory.mktemp("tiny") / "run"
    assert train_script.main(TINY + ["--run-dir", str(run)]) == 0
    return run
