"""A per-episode vehicle mix: each episode draws its plant and its command delay, flies as an env of
that vehicle alone would, and one batch mixing them compiles once."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax.env import EnvParams, UAVLanding, vehicles

needs_crazyflow = pytest.mark.skipif(not vehicles.available(), reason="the crazyflow extra is not installed")
STEPS = 40


def _fly(env: UAVLanding, seeds):
    """The final states and the UAV positions (STEPS, n, 3) of a batch flying a fixed, varied command sequence."""
    states = env.vreset_from_seed(jnp.asarray(seeds, jnp.uint32))

    def body(states, t):
        action = jnp.stack([jnp.sin(0.3 * t), jnp.cos(0.2 * t)])
        states = jax.vmap(env.step)(states, jnp.broadcast_to(0.6 * action, (len(seeds), 2)))
        return states, states.pipeline_state.uav_pos

    step = jax.jit(lambda s: jax.lax.scan(body, s, jnp.arange(STEPS, dtype=jnp.float32)))
    final, positions = step(states)
    return final, np.asarray(positions)


def _check_each_episode_flies_its_own_vehicle(mix: EnvParams, seeds, checked=None):
    """Every (plant index, delay) of `mix` drawn, and the episodes of those `checked` (default: all)
    flown as in an env of that vehicle alone."""
    env = UAVLanding(mix)
    final, mixed = _fly(env, seeds)
    episode = final.pipeline_state.episode
    plants, delays = np.asarray(episode.vehicle.plant), np.asarray(episode.vehicle.delay)
    combos = set(itertools.product(range(len(mix.plant)), mix.command_delay))
    assert set(zip(plants.tolist(), delays.tolist())) == combos  # every vehicle of the mix was drawn
    for plant, delay in sorted(combos if checked is None else checked):
        name = mix.plant[plant]
        spread = mix.vehicle_spread if name in vehicles.DRONES else 0.0
        alone = UAVLanding(mix.replace(plant=name, command_delay=delay, vehicle_spread=spread))
        index = np.flatnonzero((plants == plant) & (delays == delay))
        _, own = _fly(alone, np.asarray(seeds)[index])
        np.testing.assert_allclose(mixed[:, index], own, atol=1e-4,
                                   err_msg=f"{name} with a {delay}-step delay")
    return mixed, plants, delays


MIX = EnvParams(plant=("point_mass", "attitude"), command_delay=(0, 2), task="tracking")


@pytest.mark.slow  # about 30 s on 2 cores (three batches compiled)
def test_a_mixed_batch_flies_each_episode_as_its_own_vehicle():
    """Point mass and attitude plant, delays 0 and 2: the point mass's episodes with the 2-step delay
    and the attitude plant's without move as in an env of that vehicle alone (a delay or plant taken
    from the other draw would fail one of them), and the attitude plant's more than 0.1 m away from
    the point mass's; the draws near the mix's shares. test_every_vehicle_and_delay_of_a_mix_flies_as_alone
    checks all four."""
    seeds = np.arange(32)
    mixed, plants, delays = _check_each_episode_flies_its_own_vehicle(MIX, seeds, checked={(0, 2), (1, 0)})
    attitude = np.flatnonzero((plants == 1) & (delays == 0))
    _, as_point_mass = _fly(UAVLanding(MIX.replace(plant="point_mass", command_delay=0)), seeds[attitude])
    assert np.abs(mixed[:, attitude] - as_point_mass).max() > 0.1  # the check tells the vehicles apart
    many = UAVLanding(MIX.replace(command_delay=(0, 1, 2))).vreset_from_seed(jnp.arange(3000, dtype=jnp.uint32))
    many = many.pipeline_state.episode.vehicle
    for draws, values in ((many.plant, 2), (many.delay, 3)):
        shares = np.bincount(np.asarray(draws), minlength=values) / 3000
        assert np.abs(shares - 1 / values).max() < 0.03


def test_one_vehicle_draws_none():
    """An env of one vehicle and one delay draws neither (its state's layout as before the mix)."""
    episode = UAVLanding(EnvParams(plant="attitude", command_delay=1)).reset(jax.random.key(0)).pipeline_state.episode
    assert episode.vehicle is None


def test_a_vehicle_mix_compiles_once():
    env = UAVLanding(EnvParams(plant=("point_mass", "attitude"), command_delay=(0, 2)))
    states = jax.vmap(env.reset)(jax.random.split(jax.random.key(2), 16))
    step = jax.jit(jax.vmap(env.step))
    for _ in range(3):
        states = step(states, jnp.zeros((16, 2)))
    assert step._cache_size() == 1


@pytest.mark.slow  # about 40 s on 2 cores (five batches compiled)
def test_every_vehicle_and_delay_of_a_mix_flies_as_alone():
    _check_each_episode_flies_its_own_vehicle(MIX, np.arange(32))


@needs_crazyflow
@pytest.mark.slow  # about 20 s on 2 cores (a drone's batch compiled three times)
def test_a_mix_with_a_drone_flies_it_as_alone():
    """hb_x500 (randomised) beside the point mass: each flies as alone, its crash rule its own."""
    mix = EnvParams(plant=("point_mass", "hb_x500"), command_delay=(0, 1), vehicle_spread=0.2, task="tracking")
    _check_each_episode_flies_its_own_vehicle(mix, np.arange(24))


def test_bad_mix_settings_get_one_line():
    with pytest.raises(ValueError, match="plant must name at least one vehicle"):
        EnvParams(plant=())
    with pytest.raises(ValueError, match="plant must be one of"):
        EnvParams(plant=("point_mass", "dji_m210"))
    with pytest.raises(ValueError, match=r"command_delay must be in \[0, max_steps\), got -1"):
        EnvParams(command_delay=(0, -1))
    with pytest.raises(ValueError, match="vehicle_spread randomises a crazyflow drone; plant point_mass, attitude"):
        EnvParams(plant=("point_mass", "attitude"), vehicle_spread=0.2)


def test_a_run_of_one_nominal_vehicle_from_before_the_mix_still_reads():
    """A format-5 run held its plant and delay as one value and the same state as today's when it
    flew one nominal vehicle: it reads, its vehicle a mix of one. One that randomised a drone held
    another state: it is refused in one line."""
    from uavland_jax.training.settings import TrainArgs, args_from_meta, run_meta

    meta = run_meta(TrainArgs(), EnvParams())
    meta["format"] = 5
    meta["args"]["env"].update(plant="attitude", command_delay=1)
    meta["env"].update(plant="attitude", command_delay=1)
    env = args_from_meta(meta).env
    assert (env.plant, env.command_delay) == (("attitude",), (1,))
    meta["env"]["vehicle_spread"] = 0.2
    with pytest.raises(ValueError, match="run format 5, this version reads 6"):
        args_from_meta(meta)
