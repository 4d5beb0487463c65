import jax.numpy as jnp
import numpy as np

from uavland_jax.evaluation.metrics import alive_mask, episode_metrics


def test_alive_mask_keeps_the_terminating_step():
    done = jnp.array([[0.0], [0.0], [1.0], [0.0], [1.0]])
    np.testing.assert_array_equal(alive_mask(done)[:, 0], [1, 1, 1, 0, 0])


def test_episode_metrics_on_hand_made_records():
    # Two episodes, 4 steps after the initial row. Episode 0 lands at step 2; episode 1 runs on.
    records = {
        "done": jnp.array([[0, 0], [0, 0], [1, 0], [0, 0], [0, 1]], jnp.float32),
        "err_x": jnp.array([[9, 9], [3, 1], [4, 1], [99, 1], [99, 1]], jnp.float32),
        "err_y": jnp.array([[9, 9], [0, 2], [0, 2], [99, 2], [99, 2]], jnp.float32),
        "tracked": jnp.array([[0, 0], [0, 1], [1, 1], [0, 0], [0, 1]], jnp.float32),
        "success": jnp.array([[0, 0], [0, 0], [1, 0], [0, 0], [0, 0]], jnp.float32),
        "crash": jnp.array([[0, 0], [0, 0], [0, 0], [1, 0], [0, 1]], jnp.float32),
        "platform_invalid": jnp.array([[0, 0], [0, 0], [0, 0], [0, 1], [0, 0]], jnp.float32),
        "platform_clipped": jnp.array([[1, 1], [1, 0], [0, 1], [1, 1], [0, 1]], jnp.float32),
    }
    m = episode_metrics(records)
    np.testing.assert_allclose(m["rmse_x"], [np.sqrt((9 + 16) / 2), 1.0], rtol=1e-6)
    np.testing.assert_allclose(m["rmse_y"], [0.0, 2.0])
    np.testing.assert_allclose(m["tsr"], [50.0, 75.0])
    np.testing.assert_array_equal(m["landed"], [1, 0])
    np.testing.assert_array_equal(m["crashed"], [0, 1])  # episode 0's later crash row is masked
    np.testing.assert_array_equal(m["platform_invalid"], [0, 1])
    np.testing.assert_array_equal(m["platform_clipped_steps"], [1, 3])  # the initial row never counts
    np.testing.assert_array_equal(m["steps"], [2, 4])
