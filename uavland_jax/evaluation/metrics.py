"""Per-episode metrics from rollout records (arrays shaped (steps + 1, episodes))."""

import jax.numpy as jnp


def alive_mask(done):
    """1 for the initial row and every step up to and including the first `done`."""
    ended_before = jnp.cumsum(done, axis=0) - done > 0
    return (~ended_before).astype(jnp.float32)


def episode_metrics(records):
    """RMSE x and y (m) and TSR (%, Eq. 10) over each episode's live steps after the initial
    observation, and whether it landed, crashed or its platform went non-finite. Returns arrays of shape (episodes,)."""
    mask = alive_mask(records["done"])[1:]
    count = jnp.maximum(mask.sum(0), 1.0)
    mean = lambda x: (x[1:] * mask).sum(0) / count  # noqa: E731
    metrics = {
        "rmse_x": jnp.sqrt(mean(records["err_x"] ** 2)),
        "rmse_y": jnp.sqrt(mean(records["err_y"] ** 2)),
        "tsr": 100.0 * mean(records["tracked"]),
        "landed": (records["success"][1:] * mask).max(0),
        "crashed": (records["crash"][1:] * mask).max(0),
        "platform_invalid": (records["platform_invalid"][1:] * mask).max(0),
        "platform_clipped_steps": (records["platform_clipped"][1:] * mask).sum(0),
        "steps": mask.sum(0),
    }
    if "in_view" in records:  # a camera's: the share of steps it saw the platform (%, the paper's Table 4)
        metrics["in_view"] = 100.0 * mean(records["in_view"])
    return metrics
