"""The actor network alone as ONNX (jax2onnx converts Flax's apply), for users who run the
perception elsewhere; onnxruntime runs it back. Both come with the `export` extra
(pip install -e ".[export]")."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uavland_jax.agents.ddpg.networks import Actor
from uavland_jax.deploy.export import flax_params
from uavland_jax.deploy.numpy_controller import NumpyController

ONNX_FILE = "actor.onnx"
INPUT_NAME, OUTPUT_NAME = "actor_input", "action"


class MissingExtra(RuntimeError):
    """jax2onnx or onnxruntime is not installed."""


def _require(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise MissingExtra(f"the ONNX export needs {module}: pip install -e '.[export]' (or pass --no-onnx)") from None


def actor_onnx(controller: NumpyController) -> bytes:
    """The ONNX model of the exported controller's actor: input (batch, actor inputs) float32, output
    (batch, actions) in [-1, 1]."""
    _require("jax2onnx")
    from jax2onnx import to_onnx

    actor_settings = controller.settings["actor"]
    actor = Actor(hidden=actor_settings["hidden"], action_size=actor_settings["output_size"])
    params = flax_params(controller.layers)
    model = to_onnx(lambda x: actor.apply(params, x), inputs=[("batch", actor_settings["input_size"])],
                    model_name="uavland_actor", input_names=[INPUT_NAME], output_names=[OUTPUT_NAME])
    return model.SerializeToString()


def run_onnx(path: Path, inputs: np.ndarray) -> np.ndarray:
    """The ONNX actor at `path` on `inputs` (n, actor inputs), with onnxruntime on the CPU."""
    ort = _require("onnxruntime")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run([OUTPUT_NAME], {INPUT_NAME: np.asarray(inputs, np.float32)})[0]
