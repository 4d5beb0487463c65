"""What the controller sees: the true 12-value state (Eq. 1 order) through Gaussian noise, a
fixed latency and held (not updated) observations during the intermittent window (§4.2) or a
per-step dropout."""

import jax.numpy as jnp

from uavland_jax.env.params import LANDING, EnvParams

OBS_SIZE = 12


def true_observation(uav_pos, uav_vel, plat_pos, plat_vel):
    """Eq. 1 order: UAV x, y, z, vx, vy, vz, platform x, y, z, vx, vy, vz (m, m/s, z up)."""
    return jnp.concatenate([uav_pos, uav_vel, plat_pos, plat_vel])


def noise_mask(params: EnvParams):
    """Which of the 12 values receive noise."""
    uav = 1.0 if params.noise_on_uav else 0.0
    return jnp.array([uav] * 6 + [1.0] * 6, jnp.float32)


def in_window(step, window_start, window_len):
    """The paper's intermittent interval [S_i, S_i + L) of observation indices."""
    return (step >= window_start) & (step < window_start + window_len)


def window_start(u, window_len, task, params: EnvParams):
    """The window's first held observation index from one U(0, 1) draw: uniform in
    [1, max_steps - L] in a tracking episode (§4.2), in [1, min(landing_window_latest,
    max_steps - L)] in a landing episode, so the window hits the descent."""
    slots = params.max_steps - window_len
    slots = jnp.where(task == LANDING, jnp.minimum(slots, params.landing_window_latest), slots)
    return 1 + jnp.minimum((u * slots).astype(jnp.int32), slots - 1)


def noisy_reading(true_obs, gauss, noise_std, params: EnvParams):
    """The sensor's reading: the truth plus noise_std times standard normal draws."""
    return true_obs + noise_std * noise_mask(params) * gauss


def sense(queue, held, true_obs, gauss, noise_std, hold, params: EnvParams):
    """One observation. `queue` holds the latency_steps noisy readings not yet released (shape
    (max(latency_steps, 1), 12), unused without latency); `held` is the previous observation,
    repeated when `hold` is true. Returns (queue, obs)."""
    reading = noisy_reading(true_obs, gauss, noise_std, params)
    if params.latency_steps:
        released = queue[0]
        queue = jnp.concatenate([queue[1:], reading[None]], axis=0)
    else:
        released = reading
    return queue, jnp.where(hold, held, released)
