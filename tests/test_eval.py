"""eval.py and the evaluation protocols: intervals, shared episodes, the --dump files, bad
checkpoints and atomic results."""


import jax
import numpy as np
import pytest

from uavland_jax import UAVLanding
from uavland_jax.control import pid_controller
from uavland_jax.control.base import Controller
from uavland_jax.evaluation.intervals import mean_interval, wilson_interval
from uavland_jax.evaluation.protocols import Condition, Evaluator
from uavland_jax.files import write_atomically
from uavland_jax.rollout import rollout

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts


def test_wilson_interval_against_hand_values():
    low, high = wilson_interval(50, 100)  # z = 3: centre 0.5, half 3 * sqrt(0.0025 + 0.000225) / 1.09
    np.testing.assert_allclose([low, high], [0.5 - 0.143674, 0.5 + 0.143674], atol=1e-5)
    low, high = wilson_interval(0, 100)
    assert low == 0.0
    np.testing.assert_allclose(high, 9 / 109, rtol=1e-6)  # z^2 / (n + z^2) at p = 0
    np.testing.assert_allclose(wilson_interval(100, 100), [100 / 109, 1.0])  # mirror image


def test_mean_interval_is_three_standard_errors():
    mean, low, high = mean_interval([1.0, 2.0, 3.0, 4.0])
    se = np.std([1, 2, 3, 4], ddof=1) / 2
    np.testing.assert_allclose([mean, low, high], [2.5, 2.5 - 3 * se, 2.5 + 3 * se])


def hover(env):
    """A controller that always commands zero velocity (a second, different controller)."""
    zero = env.velocity_to_action(jax.numpy.zeros(3))
    return Controller(lambda obs, episode: (), lambda carry, obs: (carry, zero))


def test_a_rollout_records_the_carry_its_controller_acted_with():
    """rollout(record_carry=True) hands `record` the controller's carry after each act (the initial one on the
    first row): a controller that counts its steps records 0, 1, 2, ..."""
    env = UAVLanding()
    zero = env.velocity_to_action(jax.numpy.zeros(3))
    counting = Controller(lambda obs, episode: jax.numpy.int32(0), lambda carry, obs: (carry + 1, zero))
    rows = rollout(env, counting, jax.random.key(0), 3, 5, record=lambda state, action, carry: carry,
                   record_carry=True)
    np.testing.assert_array_equal(rows, np.repeat(np.arange(6)[:, None], 3, axis=1))


def test_every_controller_sees_the_same_episodes():
    evaluator = Evaluator({"pid": pid_controller, "hover": hover}, episodes=3, trajectories=("linear", "random2"))
    condition = Condition("tracking", 2.0, 50)
    _, pid = evaluator.run("pid", condition, dump=True)
    _, still = evaluator.run("hover", condition, dump=True)
    np.testing.assert_array_equal(pid["plat_pos"], still["plat_pos"])  # the platform ignores the UAV
    np.testing.assert_array_equal(pid["window_start"], still["window_start"])
    np.testing.assert_array_equal(pid["uav_pos"][0], still["uav_pos"][0])  # the same starts
    assert not np.allclose(pid["uav_pos"][-1], still["uav_pos"][-1])  # but different flights


def test_results_are_written_whole_or_not_at_all(tmp_path):
    path = tmp_path / "results.json"
    path.write_text("old")
    with pytest.raises(TypeError):
        write_atomically(path, 12345)  # fails while writing
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]
    write_atomically(path, "new")
    assert path.read_text() == "new"
