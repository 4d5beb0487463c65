"""Run by test_parallel.py in a fresh process with two host devices: trains and evaluates with
the env batch on one device and split over two, and prints what the test compares (JSON)."""

import os

os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"

import json  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from uavland_jax import EnvParams, UAVLanding  # noqa: E402
from uavland_jax.agents.ddpg import DDPGConfig  # noqa: E402
from uavland_jax.agents.off_policy import OffPolicyTrainer, ReplayConfig  # noqa: E402
from uavland_jax.agents.registry import make_agent  # noqa: E402
from uavland_jax.evaluation.protocols import landing_grid  # noqa: E402
from uavland_jax.parallel import make_mesh  # noqa: E402


def run(num_devices: int) -> dict:
    env = UAVLanding(EnvParams(action_dims=3, trajectory=("linear", "circular"), noise_std=(0.0, 1.0)))
    agent = make_agent("ddpg", env.params, DDPGConfig(explore_decay_steps=1_000_000))
    replay = ReplayConfig(batch_size=32, buffer_size=4096, warmup=64, updates_per_step=2)
    trainer = OffPolicyTrainer(env, agent, num_envs=16, steps_per_epoch=20, replay=replay, mesh=make_mesh(num_devices))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    epoch = jax.jit(trainer.epoch)
    hlo = epoch.lower(state).compile().as_text()
    for _ in range(3):
        state, stats = epoch(state)
    grid = jax.jit(lambda p, k: landing_grid(env, trainer.controller(p, env), k, (0.0,), 8, mesh=trainer.mesh))
    landing = grid(trainer.policy_params(state), jax.random.PRNGKey(1))
    uav_pos = state.runner.env_state.pipeline_state.uav_pos
    return dict(
        devices=len(uav_pos.sharding.device_set),
        updates=int(state.agent.updates), all_reduce="all-reduce" in hlo,
        actor=np.concatenate([np.ravel(x) for x in jax.tree.leaves(state.agent.actor_params)]).tolist(),
        uav_pos=np.asarray(uav_pos).ravel().tolist(),
        critic_loss=float(stats["critic_loss"]), landing=np.asarray(landing).ravel().tolist())


def uneven_error() -> str:
    try:
        env = UAVLanding(EnvParams(action_dims=3))
        OffPolicyTrainer(env, make_agent("ddpg", env.params, total_steps=1), num_envs=15, steps_per_epoch=1,
                         replay=ReplayConfig(buffer_size=1000, warmup=256), mesh=make_mesh(2))
    except ValueError as error:
        return str(error)
    return ""


if __name__ == "__main__":
    print(json.dumps({"jax_devices": jax.device_count(), "one": run(1), "two": run(2), "uneven": uneven_error()}))
