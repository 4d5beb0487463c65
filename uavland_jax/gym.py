"""Gymnasium 1.x adapters of the env (the `gym` extra: pip install -e ".[gym]").

    import gymnasium, uavland_jax.gym              # importing uavland_jax.gym registers the id
    env = gymnasium.make("UAVLanding-v0", trajectory="circular", noise_std=2.0)
    envs = gymnasium.make_vec("UAVLanding-v0", num_envs=4096, vectorization_mode="vector_entry_point")

`UAVLandingEnv` is one env (`gymnasium.Env`); `UAVLandingVectorEnv` (`gymnasium.vector.VectorEnv`)
steps N envs in one jitted, vmapped call and resets finished ones on the next step (Gymnasium's
NEXT_STEP autoreset: the action given to a finished env is ignored, and it returns its first
observation with reward 0). Keyword arguments are EnvParams fields (the task, trajectory, sigma
and window mixes, dropout, latency, ...). The observation is the 12 readings (Eq. 1 order, m and
m/s), the action the env's in [-1, 1] (vx, vy; with action_dims=3 also vz); `terminated` is a
landing, a crash or an invalid platform, `truncated` the 30 s limit; `info` holds the env's
metrics (from the true state). The same seed gives the same episodes.

An action of another shape than the action space's is a ValueError. Stepping before `reset()`,
or `UAVLandingEnv` stepped again after its episode ended, raises `gymnasium.error.ResetNeeded`
(Gymnasium's own envs only warn there; the steps after a landing or a crash are not the task's,
so a learner fed them would learn from transitions that never happen).
"""

from __future__ import annotations

import functools

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from uavland_jax.env import EnvParams, UAVLanding
from uavland_jax.env import random as env_random
from uavland_jax.env.sensors import noisy_values

ENV_ID = "UAVLanding-v0"


def observation_space(params: EnvParams) -> spaces.Box:
    """The readings' bounds: those of the true state (the UAV's position is bounded by how far it can fly in an
    episode), unbounded where the sensor adds Gaussian noise."""
    hx, hy = params.half_arena
    reach = params.init_offset_max + params.uav_vxy_max * params.dt * params.max_steps
    low_vz, high_vz = params.vz_up_limits
    top = params.start_altitude + high_vz * params.dt * params.max_steps
    v, w = params.uav_vxy_max, params.platform_v_max
    low = np.array([-hx - reach, -hy - reach, 0.0, -v, -v, low_vz, -hx, -hy, 0.0, -w, -w, 0.0], np.float32)
    high = np.array([hx + reach, hy + reach, top, v, v, high_vz, hx, hy, 0.0, w, w, 0.0], np.float32)
    noisy = noisy_values(params)
    low, high = np.where(noisy, -np.inf, low).astype(np.float32), np.where(noisy, np.inf, high).astype(np.float32)
    if params.accel_std is not None:  # an accelerometer's three values, its noise Gaussian
        extra = np.full(params.observation_size - len(low), np.inf, np.float32)
        low, high = np.concatenate([low, -extra]), np.concatenate([high, extra])
    return spaces.Box(low, high, dtype=np.float32)


def action_space(params: EnvParams) -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (params.action_dims,), np.float32)


def _flags(state) -> tuple[jax.Array, jax.Array]:
    """(terminated, truncated) as Gymnasium means them."""
    truncated = state.info["truncation"] > 0
    return (state.done > 0) & ~truncated, truncated


@functools.lru_cache(maxsize=16)
def _jitted(params: EnvParams):
    """(env, jitted reset_from_seed, jitted step giving the state and its flags) of one env's settings,
    compiled once a process however many envs are made with them (a SyncVectorEnv of N makes N)."""
    uav = UAVLanding(params)

    def step(state, action):
        state = uav.step(state, action)
        return state, *_flags(state)

    return uav, jax.jit(uav.reset_from_seed), jax.jit(step)


def _checked_action(action, space: spaces.Box) -> jax.Array:
    action = np.asarray(action, np.float32)
    if action.shape != space.shape:
        raise ValueError(f"the action must have shape {space.shape}, got {action.shape}")
    return jnp.asarray(action)


def _info(metrics: dict) -> dict:
    return {k: float(v) for k, v in jax.device_get(metrics).items()}


def _vector_info(metrics: dict) -> dict:
    """The metrics of every env, with Gymnasium's `_key` masks (every env has every key)."""
    info = {k: np.asarray(v) for k, v in metrics.items()}
    return dict(info, **{f"_{k}": np.ones(v.shape, bool) for k, v in info.items()})


class UAVLandingEnv(gymnasium.Env):
    """One env (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(self, **params):
        self.uav, self._reset, self._step = _jitted(EnvParams(**params))
        self.observation_space = observation_space(self.uav.params)
        self.action_space = action_space(self.uav.params)
        self._state, self._ended = None, False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._state, self._ended = self._reset(jnp.uint32(self.np_random.integers(2**32))), False
        return np.asarray(self._state.obs), _info(self._state.metrics)

    def step(self, action):
        if self._state is None or self._ended:
            raise gymnasium.error.ResetNeeded("the episode has ended: call reset() before stepping again"
                                              if self._ended else "call reset() before step()")
        state, terminated, truncated = self._step(self._state, _checked_action(action, self.action_space))
        self._state = state
        obs, reward, terminated, truncated = jax.device_get((state.obs, state.reward, terminated, truncated))
        self._ended = bool(terminated or truncated)
        return obs, float(reward), bool(terminated), bool(truncated), _info(state.metrics)


class UAVLandingVectorEnv(VectorEnv):
    """N envs stepped by one jitted vmapped call (see the module docstring)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, **params):
        if num_envs < 1:
            raise ValueError(f"num_envs must be positive, got {num_envs}")
        uav = UAVLanding(EnvParams(**params))
        self.uav, self.num_envs = uav, num_envs
        self.single_observation_space = observation_space(uav.params)
        self.single_action_space = action_space(uav.params)
        single = self.single_observation_space
        self.observation_space = spaces.Box(np.tile(single.low, (num_envs, 1)), np.tile(single.high, (num_envs, 1)),
                                            dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (num_envs, uav.params.action_dims), np.float32)
        reset, step = jax.vmap(uav.reset_from_seed), jax.vmap(uav.step)

        def step_or_reset(states, actions, finished):
            """Steps the envs; those that finished at the previous step start their next episode instead,
            from a hash of their last seed. Returns the states and what the step gives back."""
            stepped = step(states, actions)
            fresh = reset(env_random.hash32(states.pipeline_state.seed + jnp.uint32(0x9E3779B9)))
            pick = lambda a, b: jnp.where(finished.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)  # noqa: E731
            s = jax.tree.map(pick, fresh, stepped)
            terminated, truncated = _flags(s)
            return s, terminated | truncated, (s.obs, s.reward, terminated, truncated, s.metrics)

        # The old states' buffers are given to the new ones (17 % off a step at 256 envs).
        self._reset, self._step = jax.jit(reset), jax.jit(step_or_reset, donate_argnums=(0,))
        self._states, self._finished = None, None

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """`seed`: one int (each env's seed drawn from it) or one per env."""
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"give one seed or {self.num_envs}, got {len(seed)}")
            seeds = np.asarray(seed, np.uint32)
        else:
            if seed is not None:
                self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)
            seeds = self.np_random.integers(2**32, size=self.num_envs, dtype=np.uint32)
        self._states = self._reset(jnp.asarray(seeds))
        self._finished = jnp.zeros(self.num_envs, bool)
        return np.asarray(self._states.obs), _vector_info(jax.device_get(self._states.metrics))

    def step(self, actions):
        if self._states is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        self._states, self._finished, out = self._step(self._states, _checked_action(actions, self.action_space),
                                                       self._finished)
        obs, reward, terminated, truncated, metrics = jax.device_get(out)  # one transfer of everything
        return obs, reward, terminated, truncated, _vector_info(metrics)


gymnasium.register(id=ENV_ID, entry_point=UAVLandingEnv, vector_entry_point=UAVLandingVectorEnv)
