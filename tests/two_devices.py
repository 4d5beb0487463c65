"""Run by test_parallel.py in a fresh process with two host devices: trains and evaluates with
the env batch on one device and split over two, and prints what the test compares (JSON)."""

import os

os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"

import json  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from uavland_jax import EnvParams, UAVLanding  # noqa: E402
from uavland_jax.agents.ddpg import DDPGConfig, Trainer  # noqa: E402
from uavland_jax.parallel import make_mesh  # noqa: E402


def run(num_devices: int) -> dict:
    env = UAVLanding(EnvParams(action_dims=3, trajectory=("linear", "circular"), noise_std=(0.0, 1.0)))
    config = DDPGConfig(batch_size=32, buffer_size=4096, warmup=64, updates_per_step=2, gamma=0.95)
    trainer = Trainer(env, config, num_envs=16, steps_per_epoch=20, mesh=make_mesh(num_devices))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    epoch = jax.jit(trainer.epoch)
    hlo = epoch.lower(state).compile().as_text()
    for _ in range(3):
        state, stats = epoch(state)
    landing = jax.jit(lambda p, k: trainer.landing_grid(p, k, env, (0.0,), 8))(state.actor_params, jax.random.PRNGKey(1))
    return dict(
        devices=len(state.env_state.pipeline_state.uav_pos.sharding.device_set),
        updates=int(state.updates), all_reduce="all-reduce" in hlo,
        actor=np.concatenate([np.ravel(x) for x in jax.tree.leaves(state.actor_params)]).tolist(),
        uav_pos=np.asarray(state.env_state.pipeline_state.uav_pos).ravel().tolist(),
        critic_loss=float(stats["critic_loss"]), landing=np.asarray(landing).ravel().tolist())


def uneven_error() -> str:
    try:
        Trainer(UAVLanding(EnvParams(action_dims=3)), DDPGConfig(), num_envs=15, steps_per_epoch=1, mesh=make_mesh(2))
    except ValueError as error:
        return str(error)
    return ""


if __name__ == "__main__":
    print(json.dumps({"jax_devices": jax.device_count(), "one": run(1), "two": run(2), "uneven": uneven_error()}))
