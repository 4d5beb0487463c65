"""eval.py --animate: a GIF of seeded episodes, every controller side by side."""

import pytest
from PIL import Image

from uavland_jax.control import pid_controller, pid_kf_controller
from uavland_jax.evaluation import animation
from uavland_jax.evaluation.protocols import Condition, Evaluator

pytestmark = pytest.mark.integration  # whole runs through the library or the scripts


@pytest.mark.slow
def test_an_animation_has_a_frame_every_few_steps_of_the_longest_episode(tmp_path):
    evaluator = Evaluator({"pid": pid_controller, "pid-kf": pid_kf_controller}, 3, trajectories=("circular",))
    condition = Condition("landing", 0.0, 50)
    records = {name: evaluator.run_episodes(name, condition, [1]) for name in evaluator.controllers}
    metrics, _ = evaluator.run("pid", condition)
    last = max(animation.episode_end(r, 0) for r in records.values())
    assert last == 600 or any(r["done"][last, 0] for r in records.values())
    assert animation.episode_end(records["pid"], 0) == int(metrics["steps"][1])  # the table's episode 1
    frames = animation.animate_episode(records, 0, "test", tmp_path / "a.gif", evaluator.env.params.dt)
    assert frames == len(range(0, last + 1, animation.FRAME_STEP)) + (last % animation.FRAME_STEP > 0)
    with Image.open(tmp_path / "a.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames == frames
        width, height = animation.SIZE
        assert gif.size == (round(2 * width * animation.DPI), round(height * animation.DPI))


def test_held_readings_are_the_repeated_ones():
    import numpy as np

    obs = np.array([[1.0] * 12, [1.0] * 12, [2.0] * 12, [2.0] * 12, [2.0] * 12, [3.0] * 12])
    held = animation.held_readings(obs)
    assert held.tolist() == [False, True, False, True, True, False]
    assert animation.runs(held) == [(1, 2), (3, 5)]
