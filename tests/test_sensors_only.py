"""What a controller may know: the readings and the protocol (trajectory gains row, task), never
the episode's noise level, window, wind or vehicle. Also the noise estimator that replaces the told sigma, the
window-start rule and the per-episode task."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import episode
from uavland_jax import EnvParams, UAVLanding
from uavland_jax.agents import brax_peers, registry
from uavland_jax.control import KalmanConfig, pid_controller, pid_kf_controller
from uavland_jax.control.hybrid import HybridStrategy, hybrid_controller
from uavland_jax.env.params import LANDING, TASKS, TRACKING
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.rollout import rollout

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from noise_estimate import estimates  # noqa: E402  (the benchmark's run, on fewer episodes)

ENV = UAVLanding(EnvParams(action_dims=3, trajectory=("linear", "random2"), task=TASKS))


def learner_controllers():
    """Every learner's greedy controller, with freshly initialised networks."""
    made = {}

    def greedy(algo):
        agent = registry.make_agent(algo, ENV.params, total_steps=1)
        params = agent.policy_params(agent.init(jax.random.split(jax.random.key(1))))
        return hybrid_controller(ENV, agent.policy, lambda x: agent.greedy(params, x))

    for algo, entry in registry.ALGOS.items():
        if entry.family in registry.FAMILIES:
            made[algo] = greedy(algo)
        else:
            made[algo] = brax_peers.brax_controller(algo, brax_peers.policy_template(algo), ENV)
    return made


CONTROLLERS = {"pid": pid_controller(ENV), "pid-kf": pid_kf_controller(ENV), **learner_controllers()}


@pytest.fixture(scope="module")
def readings():
    """One noisy landing episode's observations, with a window and dropout, flown by the PID."""
    env = UAVLanding(ENV.params.replace(dropout_prob=0.2))
    ep = episode(trajectory=1, noise_std=2.0, window_len=30, window_start=20)
    records = rollout(env, pid_controller(env), jax.random.key(0), 1, 200,
                      jax.tree.map(lambda x: x[None], ep), record=lambda s, a: dict(obs=s.obs, done=s.done))
    return records["obs"][:, 0]


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_commands_do_not_depend_on_the_noise_level_or_the_window(name, readings):
    """The same readings with another sigma and window in the episode give bit-identical commands."""
    controller = CONTROLLERS[name]

    def commands(ep):
        carry = controller.init(readings[0], ep)
        return jax.lax.scan(controller.act, carry, readings[1:])[1]

    told = jax.jit(commands)
    base = np.asarray(told(episode(trajectory=1, noise_std=2.0, window_len=30, window_start=20)))
    others = (episode(trajectory=1, noise_std=0.0), episode(trajectory=1, noise_std=4.0, window_len=50, window_start=3),
              episode(trajectory=1, noise_std=2.0, window_len=30, window_start=20, wind=(4.0, -3.0), gust_std=1.0,
                      gust_tau=0.5))
    for other in others:
        np.testing.assert_array_equal(np.asarray(told(other)), base)
    assert np.isfinite(base).all() and np.ptp(base, axis=0).max() > 0  # it really flew


@pytest.mark.parametrize("sigma", [1.0, 2.0, 4.0])
def test_noise_estimate_converges_on_constant_sigma(sigma):
    after = estimates(KalmanConfig(), sigma, 64, readings=100)[-1]
    assert np.abs(after / sigma - 1).max() < 0.15


def test_noise_estimate_stays_small_at_sigma_zero():
    """Noise-free readings add nothing: the estimate only falls, at least as fast as the prior's
    weight shrinks among the 6 samples a fused reading adds."""
    fused, config = 199, KalmanConfig()
    est = estimates(config, 0.0, 64, readings=fused)
    assert np.isfinite(est).all() and (np.diff(est, axis=0) <= 1e-6).all()
    prior_only = config.noise_prior_std * np.sqrt(config.noise_prior_count / (config.noise_prior_count + 6 * fused))
    assert est[-1].max() <= prior_only * (1 + 1e-5)


def test_landing_windows_start_while_the_uav_flies():
    p = EnvParams(trajectory="linear", window_len=50, task=TASKS)
    env = UAVLanding(p)
    u = jax.random.uniform(jax.random.key(2), (4096, 7))
    eps = jax.vmap(env.sample_episode)(u)
    landing, tracking = np.asarray(eps.task) == LANDING, np.asarray(eps.task) == TRACKING
    start = np.asarray(eps.window_start)
    assert 0.4 < landing.mean() < 0.6  # the task is drawn per episode
    assert start[landing].min() == 1 and start[landing].max() == p.landing_window_latest
    assert start[tracking].max() > 400 and start[tracking].max() <= p.max_steps - 50  # §4.2: [1, N - L]
    evaluator = Evaluator({}, episodes=500, trajectories=("linear",))
    _, landing_eps = evaluator.episodes_of(Condition("landing", 0.0, 50))
    assert int(landing_eps.window_start.max()) <= p.landing_window_latest and int(landing_eps.window_start.min()) >= 1


def test_tracking_and_landing_episodes_share_one_compiled_rollout():
    evaluator = Evaluator({"pid-kf": pid_kf_controller}, episodes=4, trajectories=("linear", "random2"))
    track, _ = evaluator.run("pid-kf", Condition("tracking", 1.0))
    land, _ = evaluator.run("pid-kf", Condition("landing", 1.0, 20))
    (compiled,) = evaluator._compiled.values()
    assert compiled._cache_size() == 1
    assert (track["steps"] == ENV.params.max_steps).all() and track["landed"].sum() == 0  # altitude held
    assert land["steps"].max() < ENV.params.max_steps and land["window_seen"].all()


# The same env but for what a controller must not read: the wind, the vehicle, its delay.
WIND = dict(wind_speed=(0.0, 5.0), gust_intensity=0.4, gust_length=3.0, drag_coeff=0.9, command_delay=2)
OTHER_WORLDS = {"attitude": dict(WIND, plant="attitude", tilt_max_deg=20.0, attitude_tau=0.3),
                "hb_x500": dict(WIND, plant="hb_x500", setpoint_leash=0.3)}


@pytest.mark.parametrize("world", list(OTHER_WORLDS))
@pytest.mark.parametrize("name", ["pid", "pid-kf", "hybrid", "hybrid, disturbance estimate", "hybrid, vehicle-robust"])
def test_commands_do_not_depend_on_the_wind_or_the_vehicle(name, world, readings):
    """A controller built for a windy env with another vehicle (ours, or crazyflow's when the extra
    is installed) gives bit-identical commands on the same readings (its filter models the point
    mass; the disturbance it estimates from readings; its command history is its own)."""
    if OTHER_WORLDS[world]["plant"] != "attitude":
        pytest.importorskip("crazyflow")
    actor = lambda x: jnp.tanh(x[:2] - 0.3 * x[3:5])  # noqa: E731  (any fixed function of the input)
    kalman, recall = KalmanConfig(), {}
    if "disturbance" in name:
        kalman = KalmanConfig(disturbance_std=0.3)
    if "robust" in name:  # what a policy for slow and delayed vehicles adds (docs/vehicles.md)
        kalman, recall = KalmanConfig(disturbance_std=1.0, noise_from="deck"), dict(command_history=2,
                                                                                   command_smoothing=0.1)
        actor = lambda x: jnp.tanh(x[:2] - 0.3 * x[3:5] + 0.5 * x[8:10])  # noqa: E731  (reads its last command)
    make = {"pid": pid_controller, "pid-kf": lambda env: pid_kf_controller(env, kalman)}.get(
        name, lambda env: hybrid_controller(env, HybridStrategy(env.params, kalman=kalman, **recall), actor))

    def commands(env):
        controller = make(env)
        ep = episode(trajectory=1, noise_std=2.0, window_len=30, window_start=20)
        return jax.jit(lambda: jax.lax.scan(controller.act, controller.init(readings[0], ep), readings[1:])[1])()

    base = np.asarray(commands(ENV))
    np.testing.assert_array_equal(np.asarray(commands(UAVLanding(ENV.params.replace(**OTHER_WORLDS[world])))), base)
    assert np.isfinite(base).all() and np.ptp(base, axis=0).max() > 0
