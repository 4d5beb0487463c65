"""What a policy for slow and delayed vehicles adds to the hybrid strategy: its last commands in
the actor's input, a low-pass on the horizontal command, and a noise estimate that a vehicle the
filter's model does not fit cannot inflate (docs/vehicles.md)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.control.kalman import KalmanConfig, noise_std_estimate
from uavland_jax.env import EnvParams, UAVLanding, random
from uavland_jax.env.params import LANDING, TRACKING

PARAMS = EnvParams(task="landing", action_dims=3)
READING = jnp.zeros(12).at[2].set(5.0).at[6].set(2.0)


def test_the_actor_sees_its_last_commands_newest_first():
    policy = HybridStrategy(PARAMS, command_history=2)
    belief = policy.perceive_first(READING)
    assert policy.actor_input_size == 8 + 4 and policy.actor_input(belief).shape == (12,)
    plain = HybridStrategy(PARAMS)
    for command in ([1.0, -2.0, 0.0], [3.0, 0.5, -1.0]):
        belief = policy.perceive(belief, jnp.array(command), READING)
    seen = policy.actor_input(belief)
    np.testing.assert_array_equal(seen[:8], plain.actor_input(policy.estimate(belief)))  # the estimate as before
    np.testing.assert_allclose(seen[8:], np.array([3.0, 0.5, 1.0, -2.0]) / 5.0)


def test_the_smoothed_command_moves_its_share_of_the_way_and_the_stored_action_flies_it():
    policy = HybridStrategy(PARAMS, command_history=1, command_smoothing=0.1, vertical_priority=False)
    gain = 1.0 - np.exp(-PARAMS.dt / 0.1)
    assert policy.smoothing_gain == pytest.approx(gain)
    belief = policy.perceive(policy.perceive_first(READING), jnp.array([2.0, -1.0, 0.0]), READING)
    command = policy.command(jnp.array([0.5, 0.5]), belief, LANDING)
    np.testing.assert_allclose(command[:2], [2.0 + gain * 3.0, -1.0 + gain * 6.0], rtol=1e-6)
    stored = policy.executed_action(command, belief, LANDING)  # the action whose smoothed step is the command
    np.testing.assert_allclose(stored, [0.5, 0.5], rtol=1e-5)
    np.testing.assert_allclose(policy.command(stored, belief, LANDING), command, rtol=1e-6)


def test_a_landing_has_its_own_low_pass_and_the_stored_action_flies_it_in_either_task():
    policy = HybridStrategy(PARAMS, command_history=1, command_smoothing=0.1, landing_smoothing=0.3,
                            vertical_priority=False)
    gains = {LANDING: 1.0 - np.exp(-PARAMS.dt / 0.3), TRACKING: 1.0 - np.exp(-PARAMS.dt / 0.1)}
    assert policy.landing_smoothing_gain == pytest.approx(gains[LANDING])
    belief = policy.perceive(policy.perceive_first(READING), jnp.array([2.0, -1.0, 0.0]), READING)
    for task, gain in gains.items():
        command = policy.command(jnp.array([0.5, 0.5]), belief, task)
        np.testing.assert_allclose(command[:2], [2.0 + gain * 3.0, -1.0 + gain * 6.0], rtol=1e-6)
        np.testing.assert_allclose(policy.executed_action(command, belief, task), [0.5, 0.5], rtol=1e-5)
    one = HybridStrategy(PARAMS, command_history=1, command_smoothing=0.1, vertical_priority=False)
    np.testing.assert_array_equal(policy.command(jnp.array([0.5, 0.5]), belief, TRACKING),
                                  one.command(jnp.array([0.5, 0.5]), belief, TRACKING))


@pytest.mark.parametrize("bad, message", [
    (dict(command_history=-1), "command_history must be >= 0"),
    (dict(command_smoothing=0.1), "needs command_history >= 1"),
    (dict(command_history=1, command_smoothing=-0.1), "command_smoothing must be >= 0"),
    (dict(command_history=1, command_smoothing=float("nan")), "command_smoothing must be >= 0 and finite"),
    (dict(centring_gain=float("inf")), "centring_gain must be >= 0 and finite"),
    (dict(landing_smoothing=0.3), "landing_smoothing .* needs command_history >= 1"),
    (dict(command_history=1, landing_smoothing=0.0), "landing_smoothing must be positive and finite"),
    (dict(command_history=1, landing_smoothing=float("nan")), "landing_smoothing must be positive and finite"),
])
def test_bad_history_settings_are_one_clear_error(bad, message):
    with pytest.raises(ValueError, match=message) as error:
        HybridStrategy(PARAMS, **bad)
    assert "\n" not in str(error.value)


def test_an_unknown_noise_source_is_one_clear_error():
    with pytest.raises(ValueError, match="noise_from must be one of"):
        KalmanConfig(noise_from="everything")


def noise_estimates(noise_from: str) -> dict:
    """The filter's noise estimate after 300 steps of a tracking actor on the attitude plant with
    a one-step delay (a vehicle its point-mass model does not fit): {sigma: per-episode estimates}."""
    env = UAVLanding(EnvParams(task="tracking", action_dims=3, plant="attitude", command_delay=1,
                               trajectory="random2", noise_std=(0.0, 2.0), window_len=0))
    policy = HybridStrategy(env.params, kalman=KalmanConfig(noise_from=noise_from))
    actor = lambda x: jnp.tanh(x[:2] + 0.5 * x[6:8])  # noqa: E731  (flies toward the platform and with it)
    controller = hybrid_controller(env, policy, actor)

    def last_estimate(key):
        keys = jax.random.split(key, 128)
        states = env.vreset_from_seed(jax.vmap(random.seed_from_key)(keys))
        carry = jax.vmap(controller.init)(states.obs, states.pipeline_state.episode)

        def body(c, _):
            state, ctrl = c
            ctrl, action = jax.vmap(controller.act)(ctrl, state.obs)
            return (env.vstep(state, action), ctrl), None

        (_, ctrl), _ = jax.lax.scan(body, (states, carry), None, length=300)
        return states.pipeline_state.episode.noise_std, jax.vmap(noise_std_estimate)(ctrl[0])

    sigma, estimate = (np.asarray(x) for x in jax.jit(last_estimate)(jax.random.key(0)))
    return {s: estimate[sigma == s] for s in (0.0, 2.0)}


@pytest.mark.slow  # long rollouts' statistics
def test_the_decks_channels_estimate_the_noise_on_a_vehicle_the_model_does_not_fit():
    """On the attitude plant with a delay, the channels the point-mass model predicts read its
    mismatch as noise; the deck's height and vertical speed (known exactly) do not."""
    deck, model = noise_estimates("deck"), noise_estimates("model")
    assert min(len(deck[0.0]), len(deck[2.0])) > 30  # both sigmas drawn
    assert abs(np.median(deck[2.0]) / 2.0 - 1) < 0.1, np.median(deck[2.0])
    # Exact readings: the deck's estimate only forgets its 1 m prior (sqrt(4 / 604) m after 300 steps).
    deck0, model0 = np.median(deck[0.0]), np.median(model[0.0])
    assert deck0 < 0.1 and model0 > 0.5, (deck0, model0)
