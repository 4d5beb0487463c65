"""A controller for the paper's task flying it at another scale (env/scaling.py): it reads the
readings divided by the scale and its velocity commands come back times the scale, so it meets
the task it was built for. The scale is a fact of the deployment (the arena's units), like the
pad's size: the controller is told nothing else."""

from __future__ import annotations

from typing import Callable

from uavland_jax.control.base import Controller, HostController, WithParams
from uavland_jax.env.scaling import scaled_params
from uavland_jax.env.uav_landing import UAVLanding


def scaled_controller(make: Callable, scale: float) -> Callable:
    """make(env) -> Controller for an env `scale` times the paper's, from `make` for the paper's
    (WithParams stays WithParams, so a run's agents still share one compiled program)."""

    def build(inner, env):
        controller = inner(UAVLanding(scaled_params(env.params, 1.0 / scale)))  # the env as it believes it
        if isinstance(controller, HostController):  # NumPy batches, velocity commands in m/s
            return HostController(lambda obs, tasks: controller.init(obs / scale, tasks),
                                  lambda carry, obs: _times(controller.act(carry, obs / scale), scale),
                                  controller.reading_size)
        # A [-1, 1] action scales through the env's own action bounds, themselves scaled.
        return Controller(lambda obs, episode: controller.init(obs / scale, episode),
                          lambda carry, obs: controller.act(carry, obs / scale))

    if isinstance(make, WithParams):
        return WithParams(lambda params, env: build(lambda e: make.build(params, e), env), make.params,
                          program=f"{make.program} scaled {scale!r}")
    return lambda env: build(make, env)


def _times(carry_and_command, scale):
    carry, command = carry_and_command
    return carry, command * scale
