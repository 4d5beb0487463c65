"""A training run's lifecycle: its settings (`TrainArgs`, the one source of train.py's flags),
the trainer they build, the loop (`fit`), checkpoints, the run folder's lock and log, and loading
a run back (`load_policy`, `load_agents`, `load_training`) or continuing it (resume's rules)."""

from uavland_jax.training.checkpoint import CheckpointError
from uavland_jax.training.load import SavedPolicy, load_agents, load_policy, load_training
from uavland_jax.training.loop import EVAL_SIGMAS, FitResult, fit, run_dir_saver
from uavland_jax.training.settings import TrainArgs, build

__all__ = ["EVAL_SIGMAS", "CheckpointError", "FitResult", "SavedPolicy", "TrainArgs", "build", "fit", "load_agents",
           "load_policy", "load_training", "run_dir_saver"]
