"""crazyflow's drones as plants: the same physics as crazyflow's own Sim, crashes, wind, the env
without the extra unchanged, and one error line for a bad setting."""

import itertools
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax.env import EnvParams, UAVLanding, vehicles
from uavland_jax.evaluation.vehicles import VEHICLES

needs_crazyflow = pytest.mark.skipif(not vehicles.available(), reason="the crazyflow extra is not installed")

# A point-mass rollout of every kind of draw (noise, window, trajectory mix, wind), printed as a digest.
ROLLOUT = textwrap.dedent("""
    import hashlib, os, jax, jax.numpy as jnp, numpy as np
    from uavland_jax.env import EnvParams, UAVLanding
    env = UAVLanding(EnvParams(trajectory=("linear", "random2"), noise_std=(0.0, 1.0), window_len=(0, 20),
                               wind_speed=(0.0, 3.0)))
    state = jax.vmap(env.reset)(jax.random.split(jax.random.key(3), 16))
    def body(s, t):
        s = jax.vmap(env.step)(s, jnp.tanh(s.obs[:, 6:8] - s.obs[:, 0:2] + 0.1 * t))
        return s, (s.obs, s.reward, s.pipeline_state.uav_pos)
    out = jax.jit(lambda s: jax.lax.scan(body, s, jnp.arange(120, dtype=jnp.float32))[1])(state)
    print(hashlib.sha256(b"".join(np.asarray(x).tobytes() for x in out)).hexdigest())
    print(os.environ.get("SCIPY_ARRAY_API"))
""")


@needs_crazyflow
@pytest.mark.nightly
def test_the_point_mass_is_the_same_without_the_extra():
    """The env in this process (crazyflow importable, SciPy's array API on) and in one where
    crazyflow cannot be imported, without the flag: the same rollout bit for bit."""
    here = subprocess.run([sys.executable, "-c", ROLLOUT], capture_output=True, text=True, check=True).stdout
    blocked = "import sys; sys.modules['crazyflow'] = None\n" + ROLLOUT
    env = {k: v for k, v in os.environ.items() if k != "SCIPY_ARRAY_API"}
    without = subprocess.run([sys.executable, "-c", blocked], capture_output=True, text=True, check=True, env=env)
    (digest, flag), (digest_without, flag_without) = here.split(), without.stdout.split()
    assert (flag, flag_without) == ("1", "None") and digest == digest_without


def _sim_agreement(name: str, leash: float = 0.1, seconds: float = 2.0):
    """Worst position difference (m) between our step and crazyflow's Sim flying the same commands
    from the same state, the Sim's setpoint made by the same rule from the Sim's own state."""
    vehicle = vehicles.load(name)
    start = np.array([0.0, 0.0, 2.0], np.float32)
    sim = vehicles.crazyflow_sim(name)
    sim.data = sim.data.replace(states=sim.data.states.replace(
        pos=jnp.asarray(start)[None, None], rotor_vel=jnp.full((1, 1, 4), vehicle.hover_thrust)))
    step = jax.jit(lambda pos, vel, body, c: vehicles.vehicle_step(pos, vel, body, c, vehicle, 0.05, leash))
    pos, vel, body = jnp.asarray(start), jnp.zeros(3), vehicles.initial_body(start, vehicle)
    setpoint, worst = start.copy(), 0.0
    for k in range(round(seconds / 0.05)):
        command = np.array([2 * np.sin(0.5 * k), 1.5 * np.cos(0.3 * k), 0.5 * np.sin(0.2 * k)], np.float32)
        pos, vel, body = step(pos, vel, body, jnp.asarray(command))
        for _ in range(round(0.05 * vehicles.STATE_HZ)):
            at = np.asarray(sim.data.states.pos[0, 0])
            setpoint = at + np.clip(setpoint + command / vehicles.STATE_HZ - at, -leash, leash)
            sim.state_control(np.concatenate([setpoint, command, np.zeros(3), [0, 0, 0, 1], np.zeros(3)])
                              .astype(np.float32)[None, None])
            sim.step(vehicles.DYNAMICS_HZ // vehicles.STATE_HZ)
        worst = max(worst, float(np.abs(np.asarray(sim.data.states.pos[0, 0]) - np.asarray(pos)).max()))
    return worst, float(np.abs(np.asarray(pos) - start).max())


@needs_crazyflow
@pytest.mark.slow
@pytest.mark.parametrize("name", ["hb_x500", "cf2x_L250"])
def test_our_step_flies_as_crazyflows_sim(name):
    """2 s of changing velocity commands: positions within 0.1 mm of crazyflow's Sim (float32;
    measured 2.4e-7 m on hb_x500), while the vehicle itself moves by metres' order."""
    worst, moved = _sim_agreement(name)
    assert worst < 1e-4 and moved > 0.2


@needs_crazyflow
def test_a_crazyflow_vehicle_hovers_lands_and_crashes_when_flipped():
    env = UAVLanding(EnvParams(plant="hb_x500", init_offset_max=0.0, trajectory="linear", linear_speed=(0.0, 0.0)))
    state = env.reset(jax.random.key(0))
    start = state.pipeline_state.uav_pos
    step = jax.jit(env.step)
    hover = env.velocity_to_action(jnp.zeros(3))
    for _ in range(40):  # Table 2 descends onto the still platform below
        state = step(state, hover)
    assert float(state.pipeline_state.uav_pos[2]) < float(start[2]) - 1.0 and not float(state.metrics["crash"])
    assert float(jnp.abs(state.pipeline_state.uav_pos[:2] - start[:2]).max()) < 0.05
    flipped = state.pipeline_state.body.replace(quat=jnp.array([1.0, 0.0, 0.0, 0.0]))  # upside down
    state = step(state.replace(pipeline_state=state.pipeline_state.replace(body=flipped)), hover)
    assert float(state.metrics["crash"]) == 1.0 and float(state.done) == 1.0


@needs_crazyflow
def test_wind_pushes_a_crazyflow_vehicle_downwind():
    """With the command held at zero, 2 s of 4 m/s wind moves hb_x500 downwind (its identified drag
    on the air-relative velocity), and still air leaves it where it was."""
    moved = {}
    for speed in (0.0, 4.0):
        env = UAVLanding(EnvParams(plant="hb_x500", task="tracking", wind_speed=speed, gust_intensity=0.0))
        state = env.reset(jax.random.key(1))
        wind = state.pipeline_state.episode.wind
        start = state.pipeline_state.uav_pos
        step = jax.jit(env.step)
        for _ in range(40):
            state = step(state, jnp.zeros(2))
        moved[speed] = float(jnp.dot(state.pipeline_state.uav_pos[:2] - start[:2], wind) / jnp.maximum(speed, 1.0))
    assert abs(moved[0.0]) < 1e-6 and moved[4.0] > 0.02


@needs_crazyflow
@pytest.mark.slow  # about 10 s on 2 cores (two compiled batches)
def test_randomised_vehicles_stay_inside_their_ranges_in_one_compiled_batch():
    """One batch mixes 64 drawn vehicles in one compiled step."""
    env = UAVLanding(EnvParams(plant="hb_x500", vehicle_spread=0.2))
    keys = jax.random.split(jax.random.key(4), 64)
    states = jax.jit(jax.vmap(env.reset))(keys)
    factors = np.asarray(states.pipeline_state.episode.vehicle.factors)
    assert factors.shape == (64, len(vehicles.SPREAD)) and (factors >= 0.8).all() and (factors <= 1.2).all()
    assert (factors.std(0) > 0.05).all()  # each factor drawn per episode
    nominal = jax.jit(jax.vmap(UAVLanding(EnvParams(plant="hb_x500")).reset))(keys)
    assert nominal.pipeline_state.episode.vehicle is None  # the other draws untouched by the vehicle's
    np.testing.assert_array_equal(nominal.pipeline_state.uav_pos, states.pipeline_state.uav_pos)
    step = jax.jit(jax.vmap(env.step))
    for _ in range(3):
        states = step(states, jnp.zeros((64, 2)))
    assert step._cache_size() == 1 and np.isfinite(np.asarray(states.pipeline_state.uav_pos)).all()


@needs_crazyflow
def test_a_heavier_vehicle_sinks_where_the_nominal_one_holds():
    """Its controller assumes the nominal mass: in 0.5 s of hover 20 % more mass sinks it about three
    times as far as the nominal one's settling sag (measured 0.16 m against 0.04 m), 20 % less lifts it."""
    vehicle = vehicles.load("hb_x500")
    start = jnp.array([0.0, 0.0, 5.0])
    step = jax.jit(lambda body, factors: vehicles.vehicle_step(start, jnp.zeros(3), body, jnp.zeros(3), vehicle,
                                                               0.5, 0.1, None, factors))
    sag = {mass: 5.0 - float(step(vehicles.initial_body(start, vehicle), factors)[0][2])
           for mass, factors in ((1.0, None), (1.2, jnp.array([1.2, 1.0, 1.0, 1.0])),
                                 (0.8, jnp.array([0.8, 1.0, 1.0, 1.0])))}
    assert 0 < sag[1.0] < 0.08 and sag[1.2] > 2 * sag[1.0] and sag[0.8] < 0


def test_bad_vehicle_settings_get_one_line():
    with pytest.raises(ValueError, match="plant must be one of"):
        EnvParams(plant="dji_m210")
    with pytest.raises(ValueError, match="setpoint_leash"):
        EnvParams(setpoint_leash=-1.0)
    with pytest.raises(ValueError, match="vehicle_spread randomises a crazyflow drone"):
        EnvParams(vehicle_spread=0.2)
    with pytest.raises(ValueError, match="ground_effect acts on a crazyflow drone; plant point_mass has none"):
        EnvParams(ground_effect=True)
    with pytest.raises(ValueError, match="dynamics_hz must be a positive multiple of 100, got 150"):
        EnvParams(dynamics_hz=150)  # the point mass has no drone to run at that rate, but the value is wrong anywhere
    if vehicles.available():
        with pytest.raises(ValueError, match="multiple of 1/100 s"):
            EnvParams(plant="hb_x500", dt=0.055)
        with pytest.raises(ValueError, match="dynamics_hz must be a positive multiple of 100"):
            EnvParams(plant="hb_x500", dynamics_hz=250)
    else:
        with pytest.raises(ValueError, match=r"needs crazyflow.*uavland_jax\[crazyflow\]"):
            EnvParams(plant="hb_x500")


@needs_crazyflow
def test_the_ground_effect_of_the_vehicles_section_reaches_the_drones_alone():
    from uavland_jax.evaluation.vehicles import vehicle_params

    asked = {label: vehicle_params(label, EnvParams(), ground_effect=True).ground_effect for label in VEHICLES}
    assert asked == {label: label not in ("point mass", "attitude, 1-step delay") for label in VEHICLES}
    assert not any(vehicle_params(label, EnvParams()).ground_effect for label in VEHICLES)


def test_every_evaluated_vehicle_is_a_plant_the_env_knows():
    from uavland_jax.env.params import PLANTS

    assert {fields["plant"] for fields in VEHICLES.values()} <= set(PLANTS)
    if vehicles.available():
        from crazyflow.dynamics.core import supported_drones

        assert set(vehicles.DRONES) == {str(d) for d in supported_drones("so_rpy_rotor_drag")}


@needs_crazyflow
@pytest.mark.nightly
def test_the_vehicles_section_has_a_cell_for_every_vehicle_sigma_and_window(tmp_path):
    """eval.py --vehicles' library half: both sections, every vehicle a column, its table and figure;
    a run trained on a randomised drone still evaluates every vehicle nominal."""
    from uavland_jax.control import pid_controller
    from uavland_jax.evaluation import plots
    from uavland_jax.evaluation.vehicles import SECTIONS, evaluate_vehicles, vehicle_tables

    trained_on = EnvParams(plant="hb_x500", vehicle_spread=0.2)
    results = evaluate_vehicles({"pid": pid_controller}, trained_on, 2, 0, ("linear",), 50)
    for section in SECTIONS:
        for sigma in ("0.0", "2.0"):
            cells = results[section]["pid"]["linear"][sigma]
            assert list(cells) == list(VEHICLES) and all(c["episodes"] == 2 for c in cells.values())
    assert all(v["vehicle_spread"] == 0.0 for v in results["vehicles_meta"]["vehicles"].values()
               if "vehicle_spread" in v)
    tables = vehicle_tables(results)
    assert [t.name for t in tables] == list(SECTIONS) and all(len(t.rows) == 2 for t in tables)
    plots.vehicle_curves(results, tmp_path)
    assert (tmp_path / "vehicles.png").stat().st_size > 0


def test_a_crazyflow_vehicle_without_the_extra_is_one_error_line(monkeypatch):
    monkeypatch.setattr(vehicles, "available", lambda: False)
    with pytest.raises(ValueError, match=r"^vehicle 'hb_x500' needs crazyflow, which is not installed: "
                                         r"pip install 'uavland_jax\[crazyflow\]'$"):
        EnvParams(plant="hb_x500")


@needs_crazyflow
def test_the_ground_effect_lifts_a_drone_near_the_ground_only():
    """Held at its hover thrust for one 50 ms step, hb_x500 climbs off a hover at 0.05 m with the
    ground effect (the model's ratio 1.026 there, its rotors 0.2 m above the ground) where it sinks a
    little without, and at 5 m the effect is nil; the ratio is Cheeseman and Bennett's, held below half
    a rotor radius."""
    vehicle = vehicles.load("hb_x500")
    assert float(vehicles.ground_effect(0.127, 0.127)) == pytest.approx(1 / (1 - 1 / 16))
    assert float(vehicles.ground_effect(0.0, 0.127)) == float(vehicles.ground_effect(0.0635, 0.127)) == \
        pytest.approx(4 / 3)
    rise = {}
    for height, near in itertools.product((0.05, 5.0), (True, False)):
        start = jnp.array([0.0, 0.0, height])
        pos, _, _ = vehicles.vehicle_step(start, jnp.zeros(3), vehicles.initial_body(start, vehicle), jnp.zeros(3),
                                          vehicle, 0.05, 0.1, near_ground=near)
        rise[height, near] = float(pos[2]) - height
    assert rise[0.05, True] > 1e-4 and rise[0.05, False] < -1e-4  # 0.13 mm up against 0.17 mm down
    assert abs(rise[5.0, True] - rise[5.0, False]) < 1e-5
