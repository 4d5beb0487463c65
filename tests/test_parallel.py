import json
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from uavland_jax.parallel import make_mesh, require_divisible


@pytest.mark.nightly
def test_two_devices_learn_as_one():
    """Training split over two (host) devices matches one device up to floating point, and
    really is split: the env state lives on both devices and the update all-reduces."""
    script = Path(__file__).with_name("two_devices.py")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True, timeout=600)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    one, two = result["one"], result["two"]
    assert result["jax_devices"] == 2
    assert (one["devices"], two["devices"]) == (1, 2)
    assert two["all_reduce"] and not one["all_reduce"]
    assert one["updates"] == two["updates"] > 0
    np.testing.assert_allclose(two["actor"], one["actor"], atol=1e-5)
    np.testing.assert_allclose(two["uav_pos"], one["uav_pos"], atol=1e-4)
    np.testing.assert_allclose(two["critic_loss"], one["critic_loss"], rtol=1e-4)
    assert two["landing"] == one["landing"]
    assert result["uneven"] == "num_envs (15) must be a multiple of the number of devices (2)"


def test_mesh_and_divisibility_errors():
    assert make_mesh().size == jax.device_count()
    with pytest.raises(ValueError, match="JAX sees"):
        make_mesh(jax.device_count() + 1)
    require_divisible(6, None, "num_envs")  # no mesh: anything goes
    mesh = make_mesh(1)
    require_divisible(7, mesh, "num_envs")  # one device divides everything
