import brax.envs
import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.wrappers import training as brax_training

from helpers import episode, run, truth
from uavland_jax.env import PAPER_TRAJECTORIES, EnvParams, UAVLanding

MIX = dict(trajectory=PAPER_TRAJECTORIES, noise_std=(0.0, 2.0), window_len=(0, 40),
           dropout_prob=0.1, latency_steps=2)


def test_registered_with_brax(key):
    env = brax.envs.get_environment("uav_landing", trajectory="circular", noise_std=1.5, window_len=20)
    assert isinstance(env, UAVLanding)
    assert env.params.noise_std == (1.5,) and env.observation_size == 12 and env.action_size == 2
    state = env.reset(key)
    assert state.obs.shape == (12,)
    assert {"dist", "height", "success", "crash"} <= set(state.metrics)


@pytest.mark.slow
def test_step_equal_under_jit_and_vmap(key):
    env = UAVLanding(**MIX)
    keys = jax.random.split(key, 4)
    actions = jax.random.uniform(jax.random.key(1), (4, 2), minval=-1, maxval=1)
    one = env.step(env.reset(keys[0]), actions[0])  # op by op: seconds an env
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    jitted = [step(reset(k), a) for k, a in zip(keys, actions)]
    batched = jax.jit(lambda k, a: jax.vmap(env.step)(jax.vmap(env.reset)(k), a))(keys, actions)
    chex.assert_trees_all_close(one, jitted[0], atol=1e-5)
    for i in range(4):
        chex.assert_trees_all_close(jitted[i], jax.tree.map(lambda x: x[i], batched), atol=1e-5)


def test_same_seed_same_rollout_and_other_seed_differs(key):
    env = UAVLanding(**MIX)
    actions = jnp.full((300, 2), 0.1)
    roll = jax.jit(lambda k: run(env, env.reset(k), actions))
    a, b, c = roll(key), roll(key), roll(jax.random.key(7))
    chex.assert_trees_all_equal(a, b)
    assert not np.allclose(a.obs, c.obs)


@pytest.mark.parametrize("bad", [jnp.nan, jnp.inf, -jnp.inf])
def test_non_finite_actions_never_reach_the_state(key, bad):
    env = UAVLanding(action_dims=3, **MIX)
    actions = jnp.full((100, 3), bad).at[::3, 0].set(0.5)
    steps = run(env, env.reset(key), actions)
    for leaf in jax.tree.leaves(steps):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert bool(jnp.all(jnp.isfinite(leaf)))


def _state_with(env, key, uav_pos, uav_vel=(0.0, 0.0, 0.0), plat_pos=(0.0, 0.0, 0.0)):
    state = env.reset_with(key, episode())
    sim = state.pipeline_state.replace(
        uav_pos=jnp.array(uav_pos, jnp.float32), uav_vel=jnp.array(uav_vel, jnp.float32),
        plat_pos=jnp.array(plat_pos, jnp.float32), plat_vel=jnp.zeros(3, jnp.float32),
    )
    return state.replace(pipeline_state=sim, obs=truth(sim))


def test_success_terminates_a_landing_episode(key):
    env = UAVLanding(action_dims=3, trajectory="linear", linear_speed=(0.0, 0.0))
    state = _state_with(env, key, uav_pos=(0.3, 0.0, 0.12), uav_vel=(0.0, 0.0, -1.0))
    state = env.step(state, env.velocity_to_action(jnp.array([0.0, 0.0, -1.0])))
    assert float(state.metrics["success"]) == 1.0 and float(state.done) == 1.0
    assert float(state.info["truncation"]) == 0.0 and float(state.reward) == 10.0


def test_crash_off_the_platform_terminates(key):
    env = UAVLanding(action_dims=3, trajectory="linear", linear_speed=(0.0, 0.0))
    state = _state_with(env, key, uav_pos=(2.0, 0.0, 0.05), uav_vel=(0.0, 0.0, -2.0))
    state = env.step(state, env.velocity_to_action(jnp.array([0.0, 0.0, -3.0])))
    assert float(state.metrics["crash"]) == 1.0 and float(state.metrics["success"]) == 0.0
    assert float(state.done) == 1.0 and float(state.info["truncation"]) == 0.0


def test_time_limit_is_truncation_not_termination(key):
    env = UAVLanding(task="tracking", max_steps=30)
    steps = run(env, env.reset(key), jnp.zeros((30, 2)))
    assert np.all(np.asarray(steps.done)[:-1] == 0) and float(steps.done[-1]) == 1.0
    assert float(steps.info["truncation"][-1]) == 1.0


def test_tracking_mode_holds_altitude(key):
    env = UAVLanding(task="tracking", action_dims=3)
    steps = run(env, env.reset(key), jnp.full((200, 3), -1.0))
    np.testing.assert_array_equal(steps.pipeline_state.uav_pos[:, 2], 5.0)


def test_rules_read_the_observation_not_the_truth(key):
    """With a huge noise the 2-D action's vertical command follows the noisy height."""
    env = UAVLanding(noise_std=4.0)
    clean = UAVLanding()
    state = env.reset(key)
    task = state.pipeline_state.episode.task
    noisy_vz = env.action_to_velocity(jnp.zeros(2), state.obs, task)[2]
    assert float(noisy_vz) != float(clean.action_to_velocity(jnp.zeros(2), truth(state.pipeline_state), task)[2])


def test_brax_training_wrappers_run_the_env():
    env = brax_training.wrap(UAVLanding(**MIX), episode_length=50)
    state = jax.jit(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))  # Brax uses raw uint32 keys
    step = jax.jit(env.step)
    for _ in range(60):
        state = step(state, jnp.zeros((4, 2)))
    assert state.obs.shape == (4, 12) and bool(jnp.all(jnp.isfinite(state.obs)))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(noise_std=-1.0), "noise_std"),
        (dict(noise_std=(0.0, float("nan"))), "noise_std"),
        (dict(window_len=700, max_steps=600), "window_len"),
        (dict(dt=0.0), "dt must be positive"),
        (dict(dt=-0.05), "dt must be positive"),
        (dict(task="hover"), "task"),
        (dict(action_dims=4), "action_dims"),
        (dict(dropout_prob=1.0), "dropout_prob"),
        (dict(latency_steps=-1), "latency_steps"),
        (dict(circle_speed=(1.0, 9.0)), "circle_speed"),
        (dict(dt=float("inf")), "dt must be positive and finite"),  # passed 'dt > 0'
        (dict(random2_sigma=float("inf")), "random2_sigma must be finite"),
        (dict(uav_vz_paper=(-1.0, float("inf"))), "uav_vz_paper must be finite"),
        (dict(tau=float("inf")), "tau must be positive and finite"),  # passed 'tau > 0': a UAV that never moves
        (dict(attitude_tau=float("inf")), "attitude_tau must be positive and finite"),
    ],
)
def test_invalid_parameters_fail_at_construction(kwargs, message):
    with pytest.raises(ValueError, match=message):
        EnvParams(**kwargs)
    with pytest.raises(ValueError, match=message):
        UAVLanding(**kwargs)
