import jax.numpy as jnp
import pytest

from uavland_jax.env import EnvParams, paper_vz_to_up
from uavland_jax.env.landing_rules import holding_vz, landing_vz, table2_vz_paper

P = EnvParams()

# Table 2, paper sign (positive = descend): one (height, dist) inside each of the nine cells.
CELLS = [
    (0.05, 0.5, 0.0), (0.05, 2.0, 0.5 * 0.05), (0.05, 5.0, -1.0),
    (2.0, 0.5, 1.0), (2.0, 2.0, 1.0), (2.0, 5.0, -1.0),
    (4.5, 0.5, 2.25), (4.5, 2.0, 2.25), (4.5, 5.0, 0.0),
]


@pytest.mark.parametrize("height, dist, vz_paper", CELLS)
def test_table2_nine_cells(height, dist, vz_paper):
    got = table2_vz_paper(jnp.float32(height), jnp.float32(dist), P)
    assert float(got) == pytest.approx(vz_paper, abs=1e-6)


@pytest.mark.parametrize(
    "height, dist, vz_paper",
    [
        (0.1, 0.5, 0.0),  # h = 0.1 still belongs to the lowest row (0 <= h <= 0.1)
        (0.1000001, 0.5, 0.5 * 0.1000001),
        (3.5, 5.0, -1.0), (3.5001, 5.0, 0.0),  # h = 3.5 is in the middle row
        (2.0, 0.8, 1.0), (2.0, 4.0, 1.0), (2.0, 4.0001, -1.0),  # 0.8 <= d <= 4 inclusive
    ],
)
def test_table2_boundaries(height, dist, vz_paper):
    got = table2_vz_paper(jnp.float32(height), jnp.float32(dist), P)
    assert float(got) == pytest.approx(vz_paper, abs=1e-6)


def test_sign_conversion_to_our_frame():
    assert paper_vz_to_up(2.0) == -2.0  # paper: descend 2 m/s; ours: vz = -2 (z up)
    assert P.vz_up_limits == (-3.0, 1.0)  # paper's [-1, 3] becomes [-3, 1] in our frame
    for height, dist, vz_paper in CELLS:
        ours = landing_vz(jnp.float32(height), jnp.float32(dist), P)
        assert float(ours) == pytest.approx(-vz_paper, abs=1e-6)


def test_lost_target_climbs_back_toward_start_altitude():
    # Beyond lost_dist (6 m) the UAV returns toward 5 m: up when below, down when above.
    assert float(landing_vz(jnp.float32(4.2), jnp.float32(7.0), P)) == pytest.approx(0.8, abs=1e-6)
    assert float(landing_vz(jnp.float32(1.0), jnp.float32(7.0), P)) == pytest.approx(1.0)
    assert float(landing_vz(jnp.float32(5.5), jnp.float32(7.0), P)) == pytest.approx(-0.5, abs=1e-6)
    # Table 2 alone would hold 4.2 m in place (h > 3.5, d > 4).
    assert float(table2_vz_paper(jnp.float32(4.2), jnp.float32(7.0), P)) == 0.0


@pytest.mark.parametrize("height, dist, vz", [
    (2.0, 5.0, 0.0), (2.0, 7.0, 0.0),  # where Table 2 climbs (far; lost, back toward 5 m) it holds
    (5.5, 7.0, -0.5), (4.5, 5.0, 0.0), (2.0, 2.0, -1.0),  # its descents and holds as Table 2's
    (0.05, 0.5, -0.025), (0.1, 0.5, -0.05),  # at or below land_height over the pad: on down (Table 2: hover)
    (0.05, 2.0, 0.0), (0.05, 5.0, 0.0),  # ... beside it: waits (Table 2 descends, or climbs when far)
])
def test_the_holding_vertical_holds_where_table2_climbs_and_lands_only_over_the_pad(height, dist, vz):
    """The "hold" vertical (our frame, m/s) in each of Table 2's cells that it changes, and some it keeps."""
    assert float(holding_vz(jnp.float32(height), jnp.float32(dist), P)) == pytest.approx(vz, abs=1e-6)
