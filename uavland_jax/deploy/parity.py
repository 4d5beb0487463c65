"""Do the exported controllers fly what the JAX one flies? Open loop: the JAX controller's episodes
recorded (every reading it read, every command it gave) and replayed through a NumPy or C
controller; closed loop is the Evaluator's business (HostController rows)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax.control.base import HostController
from uavland_jax.evaluation.metrics import alive_mask
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.rollout import env_keys
from uavland_jax.training.load import SavedPolicy


def record_jax(saved: SavedPolicy, evaluator: Evaluator, condition: Condition) -> dict[str, np.ndarray]:
    """The exported policy's JAX episodes of `condition`: per step (max_steps, episodes, ...) the
    reading it read, its velocity command (m/s), its actor's input, and whether the episode was
    still running (up to and including its last step); per episode `tasks` and `landed`."""
    env = evaluator.env
    controller = saved.controller(env)
    key, episodes = evaluator.episodes_of(condition)
    n = episodes.task.shape[0]

    @jax.jit
    def run(key, episodes):
        states = jax.vmap(env.reset_with)(env_keys(key, n), episodes)  # rollout's keys: the same episodes
        carry = jax.vmap(controller.init)(states.obs, states.pipeline_state.episode)

        def body(c, _):
            state, ctrl = c
            ctrl, action = jax.vmap(controller.act)(ctrl, state.obs)
            belief, command = ctrl[0], ctrl[1]
            row = dict(reading=state.obs, command=command, actor_input=jax.vmap(saved.hybrid.actor_input)(belief))
            state = jax.vmap(env.step)(state, action)
            return (state, ctrl), dict(row, done=state.done, success=state.metrics["success"])

        return jax.lax.scan(body, (states, carry), None, length=env.params.max_steps)[1]

    rows = run(key, episodes)
    # A step is flown while no earlier step ended the episode.
    done = jnp.concatenate([jnp.zeros((1, n)), rows.pop("done")])
    alive = np.asarray(alive_mask(done)[1:] > 0)
    landed = (np.asarray(rows.pop("success")) * alive).max(0) > 0
    rows = {k: np.asarray(v) for k, v in rows.items()}
    return dict(rows, alive=alive, tasks=np.asarray(episodes.task), landed=landed)


def replay(controller: HostController, recorded: dict) -> np.ndarray:
    """The commands (max_steps, episodes, 3) `controller` gives for the recorded readings (their
    first reading_size values: an accelerometer's reach only a controller that reads them)."""
    readings = recorded["reading"][..., :controller.reading_size]
    carry = controller.init(readings[0], recorded["tasks"])
    commands = []
    for reading in readings:
        carry, command = controller.act(carry, reading)
        commands.append(np.array(command))
    return np.stack(commands)


def command_gaps(commands: np.ndarray, recorded: dict, tolerance: float) -> dict:
    """How far `commands` are from the JAX commands (m/s, the largest component a step), over the
    steps the JAX episodes flew."""
    gap = np.abs(commands - recorded["command"]).max(-1)[recorded["alive"]]
    return dict(steps=int(gap.size), max=float(gap.max()), p99_99=float(np.quantile(gap, 0.9999)),
                within=float(np.mean(gap <= tolerance)), tolerance=tolerance)
