"""A Kalman filter on the 12 observed values that also uses the UAV's own velocity commands.

Every observed value is measured directly, with one noise sigma, so the filter splits exactly
into six independent (position, velocity) filters: UAV and platform, per axis x, y, z.
The filter is never told sigma: it estimates it online from its own innovations (an
innovation-based adaptive filter, Mehra 1972). E[innovation^2] = predicted variance + sigma^2,
so the running mean of innovation^2 minus the predicted variance, over every fused reading of
the episode, estimates sigma^2. It uses the channels whose prediction is nearly exact, so that
the subtracted variance is small beside sigma^2 and the estimate does not feed on itself: the
UAV's height and velocity (known at the start, then following its own commands) and the
platform's height and vertical speed (a ground vehicle). The UAV's horizontal position (its
start is not known) and the platform's horizontal channels (its manoeuvres) are left out. On a
vehicle the model does not fit, the UAV's channels read the mismatch as noise (0.74 m at sigma 0
on the attitude plant with a delay): KalmanConfig.noise_from="deck" takes the platform's height and
vertical speed alone, whose truth the known deck fixes whatever the UAV flies.

The UAV's mean prediction is its own motion model driven by the known command
(`env.dynamics.uav_step`: lag, acceleration bound, limits) and its covariance uses the lag's
linearisation; the platform's is constant velocity, its changes left to process noise. With
2 x 2 blocks every operation is elementwise, which keeps the filter cheap beside the env step. A
held observation (bitwise equal to the previous one: intermittent window or dropout) is not used
twice: the filter predicts through, and its noise estimate skips it too. With a camera that holds
the platform's values alone (KalmanConfig.hold_per_source), each source is judged apart: the
platform's filters predict through while the UAV's own readings are fused.

Optionally (KalmanConfig.disturbance_std) the UAV's x and y filters gain a third state: the
horizontal acceleration its commands do not explain (the wind's push, or a vehicle that does
not follow the model), a random walk added to the model's prediction. The hybrid controller
then subtracts it from its commands (`HybridStrategy.command`), as a velocity loop's integrator
would. It is never told the wind: it sees only the UAV's readings drift from its commands.

With an accelerometer (KalmanConfig.accelerometer; the env's accel_std, obs[12:15]) the
disturbance is measured, not only inferred: each step's mean acceleration is the model's for the
command plus the disturbance (plus the accelerometer's offset, which it reads at rest at the start:
left in, an offset of 0.05 m/s^2 read as a push cost 7-13 landing points at sigma 2), so the filter
corrects its UAV x and y states (the velocity and the disturbance) with it before predicting. The
prediction stays the command's model, which anchors the velocity (a lag forgets its errors;
integrating the accelerometer alone would let them drift).

With a rangefinder (KalmanConfig.rangefinder; the env's range_std, obs[15]) the UAV's height is
corrected by its reading each step after the rest (a scalar update of the z filter, H = [1, 0], its
design sigma range_noise_std): the height no longer rests on the model where the vehicle does not
follow it, nor on the paper's noisy height readings (at sigma 2 the mean of 250 of them has a standard
error of 0.13 m). The accelerometer cannot give the height instead: integrated twice, an offset read
from one sample at rest (0.007 m/s^2 of noise) is 0.35 m after 10 s.

With a camera (KalmanConfig.relative) the platform is seen relative to the UAV: its reading is the
UAV's own plus the camera's relative fix, so an error of the UAV's own (the GPS's) is in both and
cancels in their difference. The platform's position filters then run on that difference: the
innovation is the relative reading minus the relative estimate, and the platform's position is
placed back from the UAV's estimate (a flight stack places a detection with its own estimate, not
with the raw GPS fix). The height above the deck is then the camera's, not the GPS's. Each source
has its own sigma estimate (SOURCES), each from the channels it predicts nearly exactly: the UAV's
height and velocities for its own position and velocity, the platform's height and vertical speed
(the deck's, known not to move vertically) for the camera's, whose errors are per metre of range
(a pixel's error seen from that far). Holds are judged per source, as with hold_per_source.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from uavland_jax.checks import nonnegative, positive, require
from uavland_jax.env.dynamics import lag_gain, uav_step
from uavland_jax.env.params import EnvParams
from uavland_jax.env.sensors import ACCEL_SIZE, OBS_SIZE, RANGE_SIZE, noise_mask

# Eq. 1 indices of the six filters' (position, velocity): UAV x, y, z, then platform x, y, z.
# (NumPy constants: a module's import must not start JAX's backend, see distributed.py.)
POSITION_INDEX = np.array([0, 1, 2, 6, 7, 8])
VELOCITY_INDEX = np.array([3, 4, 5, 9, 10, 11])
RANGE_INDEX = OBS_SIZE + ACCEL_SIZE  # the rangefinder's height follows the accelerometer's readings


# The channels whose innovations estimate the noise, per filter (UAV x, y, z, platform x, y, z), as
# (positions, velocities) weights: "model", the positions of the UAV's and the platform's z and the
# velocities of the UAV's three and the platform's z; "deck", the platform's z position and velocity.
NOISE_CHANNELS = {"model": (np.array([0, 0, 1, 0, 0, 1], np.float32), np.array([1, 1, 1, 0, 0, 1], np.float32)),
                  "deck": (np.array([0, 0, 0, 0, 0, 1], np.float32), np.array([0, 0, 0, 0, 0, 1], np.float32))}

# KalmanConfig.relative's sources, each with its own sigma: the UAV's position (m) and velocity (m/s), the
# camera's relative position and the platform's velocity through it (both per metre of range); and each
# one's channels, as NOISE_CHANNELS' (positions, velocities) weights per filter, (4, 6) each.
SOURCES = ("own position", "own velocity", "camera position", "camera velocity")
_UAV_Z, _UAV_XYZ, _DECK_Z = [0, 0, 1, 0, 0, 0], [1, 1, 1, 0, 0, 0], [0, 0, 0, 0, 0, 1]
_NONE = [0] * 6
SOURCE_CHANNELS = (np.array([_UAV_Z, _NONE, _DECK_Z, _NONE], np.float32),
                   np.array([_NONE, _UAV_XYZ, _NONE, _DECK_Z], np.float32))
_PER_RANGE = np.array([0, 0, 1, 1], bool)  # the sources whose sigma is per metre of range
MIN_RANGE = 0.1  # m: a range below this is taken as this (the camera's error does not vanish at contact)


@dataclasses.dataclass(frozen=True)
class KalmanConfig:
    """The filter's process noise, its sigma estimator (prior, inflation, floor) and the task facts it uses."""

    uav_vel_std: float = 0.01  # m/s per step: the UAV model's error (its mean follows uav_step exactly)
    platform_accel_std: float = 10.0  # m/s^2: how hard the platform may change velocity, horizontally
    platform_z_accel_std: float = 0.01  # m/s^2: the platform stays on the ground (its top not known)
    floor_std: float = 0.01  # m, m/s: keeps sigma = 0 well conditioned (the filter then follows the sensor)
    noise_prior_std: float = 1.0  # m, m/s: the noise estimate before any reading ...
    noise_prior_count: float = 4.0  # ... weighted as this many noise samples (6 come with each reading)
    # The filter's sigma is this times the estimate (overstating costs less than understating).
    noise_inflation: float = 1.5
    platform_top: float | None = 0.0  # m: the landing surface's known height (ground vehicle), None: estimate it
    known_start: bool = True  # the UAV knows it starts at rest at params.start_altitude (§4.3)
    # m/s^2 per sqrt(s): how fast the unexplained horizontal acceleration may change; None: not estimated.
    disturbance_std: float | None = None
    disturbance_prior_std: float = 1.0  # m/s^2: its uncertainty before any reading
    # A source (the UAV's 6 values, the platform's 6) is held when its own values repeat, not only
    # all 12 at once: for a camera that loses the platform while GPS keeps coming.
    hold_per_source: bool = False
    # Which innovations estimate the noise (NOISE_CHANNELS): "model", the channels the filter predicts
    # nearly exactly on the point mass; "deck", the platform's height and vertical speed alone, whose
    # truth the known deck fixes on any vehicle (a vehicle the model does not fit reads as noise in "model").
    noise_from: str = "model"
    # Measure the disturbance with the accelerometer's readings (obs[12:15]); accel_noise_std is the
    # design's trust in them (m/s^2 per axis: well above a MEMS sensor's noise, to cover its bias,
    # the vehicle's vibration and the model's linearisation).
    accelerometer: bool = False
    accel_noise_std: float = 0.1
    # Fuse the rangefinder's height (obs[15], after the accelerometer's, which it needs) into the UAV's z;
    # range_noise_std is the design's trust in it (m: a lidar altimeter's data-sheet accuracy class, not
    # the env's sigma). Not with the relative filter, whose height is the camera's.
    rangefinder: bool = False
    range_noise_std: float = 0.05
    # The platform seen relative to the UAV by a camera: a relative filter, each source's own sigma (above).
    relative: bool = False

    def __post_init__(self):
        for name in ("uav_vel_std", "platform_accel_std", "platform_z_accel_std"):  # process noise (0: the model exact)
            require(nonnegative(getattr(self, name)), f"{name} must be >= 0 and finite, got {getattr(self, name)}")
        strictly_positive = ("floor_std", "noise_prior_std", "noise_prior_count", "noise_inflation",
                             "disturbance_prior_std", "accel_noise_std", "range_noise_std")
        strictly_positive += ("disturbance_std",) if self.disturbance_std is not None else ()
        for name in strictly_positive:
            value = getattr(self, name)
            require(positive(value), f"{name} must be positive and finite, got {value}")
        require(self.platform_top is None or abs(self.platform_top) < float("inf"),
                f"platform_top must be finite or None, got {self.platform_top}")
        if self.accelerometer and self.disturbance_std is None:
            raise ValueError("the filter's accelerometer measures its disturbance state: set disturbance_std")
        if self.rangefinder and not self.accelerometer:
            raise ValueError("the filter's rangefinder reads after the accelerometer: set accelerometer")
        if self.rangefinder and self.relative:
            raise ValueError("the relative filter's height is the camera's: it takes no rangefinder")
        if self.noise_from not in NOISE_CHANNELS:
            raise ValueError(f"noise_from must be one of {tuple(NOISE_CHANNELS)}, got {self.noise_from!r}")


IMU_DISTURBANCE_STD = 1.0  # m/s^2 per sqrt(s): the disturbance's random walk where the accelerometer measures it


def with_accelerometer(config: KalmanConfig) -> KalmanConfig:
    """`config` measuring its disturbance with the accelerometer (its own disturbance rate, or
    IMU_DISTURBANCE_STD)."""
    disturbance_std = config.disturbance_std or IMU_DISTURBANCE_STD
    return dataclasses.replace(config, accelerometer=True, disturbance_std=disturbance_std)


def with_rangefinder(config: KalmanConfig) -> KalmanConfig:
    """`config` with the accelerometer (with_accelerometer) and fusing the rangefinder's height."""
    return dataclasses.replace(with_accelerometer(config), rangefinder=True)


@struct.dataclass
class KalmanState:
    mean: jax.Array  # (12,) estimate in Eq. 1 order (m, m/s, z up)
    cov: jax.Array  # (6, 3): each filter's covariance [[a, b], [b, d]] as (a, b, d)
    last_obs: jax.Array  # (12,) the last observation, to recognise a held one
    # sum of the noise samples (innovation^2 - predicted variance), m^2; relative: one per source, (4,)
    noise_sum: jax.Array
    noise_count: jax.Array  # how many samples, the prior's included (relative: per source)
    # (2,) m/s^2, the estimated unexplained acceleration (0 unless estimated); with an accelerometer (4,):
    # then the accelerometer's horizontal offset, read at rest at the start (push_estimate reads the first two)
    disturbance: jax.Array
    disturbance_cov: jax.Array  # (2, 3): its covariance with the UAV's x and y (position, velocity) and its variance


def platform_z_process_std(config: KalmanConfig, params: EnvParams) -> float:
    """m/s^2: a known deck height is not a state to wander (as a small process noise, it drifted
    by 0.1-0.3 m in long episodes and Table 2 hovered above the deck or sank beside it). Relative, the
    height above the deck moves as the UAV's model errs (uav_vel_std a step)."""
    if config.relative:
        return config.uav_vel_std / params.dt
    return 0.0 if config.platform_top is not None else config.platform_z_accel_std


def push_estimate(state: KalmanState) -> jax.Array:
    """(2,) m/s^2: the estimated unexplained horizontal acceleration (the wind's push)."""
    return state.disturbance[:2]


def noise_std_estimate(state: KalmanState) -> jax.Array:
    """The filter's current estimate of the sensor's sigma (m, m/s); relative: each source's (SOURCES)."""
    return jnp.sqrt(jnp.maximum(state.noise_sum / state.noise_count, 0.0))


def camera_range(mean) -> jax.Array:
    """m: the estimated distance from the UAV to the platform (at least MIN_RANGE)."""
    return jnp.maximum(jnp.linalg.norm(mean[6:9] - mean[0:3]), MIN_RANGE)


def _measurement_var(state: KalmanState, params: EnvParams, config: KalmanConfig):
    """(position, velocity) measurement variances of the six filters, shape (2, 6)."""
    sigma = config.noise_inflation * noise_std_estimate(state)
    if config.relative:  # each source's, the camera's times the range
        sigma = jnp.where(_PER_RANGE, sigma * camera_range(state.mean), sigma)
        pos, vel = jnp.repeat(sigma[0::2], 3), jnp.repeat(sigma[1::2], 3)
        sigma = jnp.concatenate([pos[:3], vel[:3], pos[3:], vel[3:]])
    var = (sigma * noise_mask(params)) ** 2 + config.floor_std**2
    return var[POSITION_INDEX], var[VELOCITY_INDEX]


def _noise_prior(params: EnvParams, config: KalmanConfig):
    """The noise sums' and counts' prior: noise_prior_std weighted as noise_prior_count samples; relative,
    per source, the camera's per metre of the start altitude."""
    count = jnp.float32(config.noise_prior_count)
    if not config.relative:
        return count * config.noise_prior_std**2, count
    std = np.where(_PER_RANGE, config.noise_prior_std / params.start_altitude, config.noise_prior_std)
    return jnp.asarray(config.noise_prior_count * std**2, jnp.float32), jnp.full(len(SOURCES), count)


def kalman_init(obs, params: EnvParams, config: KalmanConfig = KalmanConfig()) -> KalmanState:
    """The first observation, with the prior noise estimate's variance; the platform, a ground
    vehicle, is known not to move vertically."""
    if config.accelerometer and obs.shape[-1] < OBS_SIZE + ACCEL_SIZE:
        raise ValueError("a filter with an accelerometer needs one in the observation (EnvParams.accel_std)")
    if config.rangefinder and obs.shape[-1] < RANGE_INDEX + RANGE_SIZE:
        raise ValueError("a filter with a rangefinder needs one in the observation (EnvParams.range_std)")
    disturbance = jnp.zeros(2, jnp.float32)
    if config.accelerometer:  # at rest, it reads its own offset (a flight stack calibrates it before takeoff)
        offset = obs[OBS_SIZE:OBS_SIZE + 2] if config.known_start else jnp.zeros(2, jnp.float32)
        disturbance = jnp.concatenate([disturbance, offset])
    obs = obs[:OBS_SIZE]
    noise_sum, count = _noise_prior(params, config)
    prior = KalmanState(mean=obs, cov=jnp.zeros((6, 3)), last_obs=obs, noise_sum=noise_sum, noise_count=count,
                        disturbance=disturbance, disturbance_cov=jnp.zeros((2, 3), jnp.float32))
    r_pos, r_vel = _measurement_var(prior, params, config)
    r_vel = r_vel.at[5].set(config.floor_std**2)
    mean = obs.at[11].set(0.0)
    if config.platform_top is not None and not config.relative:  # known exactly, and it stays there
        r_pos, r_vel, mean = r_pos.at[5].set(0.0), r_vel.at[5].set(0.0), mean.at[8].set(config.platform_top)
    if config.known_start:
        r_pos, mean = r_pos.at[2].set(config.floor_std**2), mean.at[2].set(params.start_altitude)
        r_vel, mean = r_vel.at[0:3].set(config.floor_std**2), mean.at[3:6].set(0.0)
    if config.relative:  # the platform placed from the UAV's estimate by the camera's relative fix
        mean = mean.at[6:9].set(mean[0:3] + obs[6:9] - obs[0:3])
    prior = prior.replace(mean=mean, cov=jnp.stack([r_pos, jnp.zeros(6), r_vel], axis=-1))
    if config.disturbance_std is None:
        return prior
    return prior.replace(disturbance_cov=prior.disturbance_cov.at[:, 2].set(config.disturbance_prior_std**2))


def kalman_predict(state: KalmanState, command, params: EnvParams, config: KalmanConfig = KalmanConfig(),
                   accel=None):
    """One dt ahead, given the velocity command (m/s, our frame) the UAV was sent (and, with an
    accelerometer, its reading over that dt, m/s^2)."""
    if config.accelerometer:
        state = _correct_with_accel(state, command, accel, params, config)
    m, dt = state.mean, params.dt
    estimated = config.disturbance_std is not None
    push = jnp.concatenate([push_estimate(state), jnp.zeros(1, jnp.float32)]) if estimated else None
    uav_pos, uav_vel = uav_step(m[0:3], m[3:6], command, params, push)
    plat_vel = m[9:12]
    plat_pos = m[6:9] + dt * plat_vel
    mean = jnp.concatenate([uav_pos, uav_vel, plat_pos, plat_vel])

    # F = [[1, dt * e], [0, e]] with e the fraction of velocity the lag keeps (1 for the platform);
    # Q = q^2 [[dt^2, dt], [dt, 1]]: velocity noise, integrated semi-implicitly into the position.
    e = jnp.array([jnp.exp(-dt / params.tau)] * 3 + [1.0] * 3, jnp.float32)
    q = jnp.array([config.uav_vel_std] * 3 + [config.platform_accel_std * dt] * 2
                  + [platform_z_process_std(config, params) * dt], jnp.float32) ** 2
    a, b, d = state.cov[:, 0], state.cov[:, 1], state.cov[:, 2]
    c = dt * e
    cov = jnp.stack([a + 2 * c * b + c * c * d + q * dt * dt, e * b + c * e * d + q * dt, e * e * d + q], axis=-1)
    state = state.replace(mean=mean, cov=cov)
    if not estimated:
        return state
    # The UAV's x and y with the disturbance: F = [[1, dt e, dt^2], [0, e, dt], [0, 0, 1]].
    f = jnp.array([[1.0, dt * e[0], dt * dt], [0.0, e[0], dt], [0.0, 0.0, 1.0]], jnp.float32)
    full = f @ _uav_xy_cov(jnp.stack([a, b, d], axis=-1), state.disturbance_cov) @ f.T
    full = full.at[:, :2, :2].add(jnp.array([[dt * dt, dt], [dt, 1.0]], jnp.float32) * q[0])
    full = full.at[:, 2, 2].add(config.disturbance_std**2 * dt)
    return _with_uav_xy_cov(state, full)


def _correct_with_accel(state: KalmanState, command, accel, params: EnvParams, config: KalmanConfig):
    """The UAV's x and y (position, velocity, disturbance) before the step, corrected by the
    accelerometer's mean acceleration over it: the model's acceleration for the command from that
    velocity, plus the disturbance (H = [0, -lag_gain, 1], the model linearised)."""
    m = state.mean
    push = jnp.concatenate([push_estimate(state), jnp.zeros(1, jnp.float32)])
    _, model_vel = uav_step(m[0:3], m[3:6], command, params, push)
    innov = accel[:2] - state.disturbance[2:] - (model_vel[:2] - m[3:5]) / params.dt
    full = _uav_xy_cov(state.cov, state.disturbance_cov)  # (2, 3, 3)
    h = jnp.array([0.0, -lag_gain(params), 1.0], jnp.float32)
    ph = full @ h  # (2, 3)
    gain = ph / (ph @ h + config.accel_noise_std**2)[:, None]
    step = gain * innov[:, None]
    mean = m.at[0:2].add(step[:, 0]).at[3:5].add(step[:, 1])
    if config.relative:  # the platform relative to the UAV is not what the accelerometer measures
        mean = mean.at[6:8].add(step[:, 0])
    full = full - gain[:, :, None] * ph[:, None, :]  # (I - K h) P
    disturbance = state.disturbance.at[:2].add(step[:, 2])
    return _with_uav_xy_cov(state.replace(mean=mean, disturbance=disturbance), full)


def _uav_xy_cov(cov, disturbance_cov):
    """The UAV's x and y (position, velocity, disturbance) covariances, (2, 3, 3)."""
    a, b, d = cov[:2, 0], cov[:2, 1], cov[:2, 2]
    pb, vb, bb = disturbance_cov[:, 0], disturbance_cov[:, 1], disturbance_cov[:, 2]
    return jnp.stack([jnp.stack([a, b, pb], -1), jnp.stack([b, d, vb], -1), jnp.stack([pb, vb, bb], -1)], -2)


def _with_uav_xy_cov(state: KalmanState, full):
    """Writes (2, 3, 3) covariances back, symmetrised."""
    full = 0.5 * (full + jnp.swapaxes(full, -1, -2))
    cov = state.cov.at[:2].set(jnp.stack([full[:, 0, 0], full[:, 0, 1], full[:, 1, 1]], -1))
    return state.replace(cov=cov, disturbance_cov=jnp.stack([full[:, 0, 2], full[:, 1, 2], full[:, 2, 2]], -1))


def kalman_correct(state: KalmanState, obs, params: EnvParams, config: KalmanConfig = KalmanConfig()):
    """Fuses a new observation, unless the sensor held the previous one, and adds its noise
    samples to the noise estimate (an accelerometer's values, obs[12:15], are the prediction's)."""
    obs = obs[:OBS_SIZE]
    r_pos, r_vel = _measurement_var(state, params, config)
    a, b, d = state.cov[:, 0], state.cov[:, 1], state.cov[:, 2]
    det = (a + r_pos) * (d + r_vel) - b * b
    # K = P S^-1 for S = P + R, written out for 2 x 2 blocks.
    k11, k12 = (a * (d + r_vel) - b * b) / det, b * r_pos / det
    k21, k22 = b * r_vel / det, (d * (a + r_pos) - b * b) / det
    innov_p = obs[POSITION_INDEX] - state.mean[POSITION_INDEX]
    if config.relative:  # the platform's relative reading against its relative estimate
        innov_p = innov_p.at[3:].set(obs[6:9] - obs[0:3] - (state.mean[6:9] - state.mean[0:3]))
    innov_v = obs[VELOCITY_INDEX] - state.mean[VELOCITY_INDEX]
    mean = state.mean.at[POSITION_INDEX].add(k11 * innov_p + k12 * innov_v)
    mean = mean.at[VELOCITY_INDEX].add(k21 * innov_p + k22 * innov_v)
    # (I - K) P, symmetrised.
    new_a = (1 - k11) * a - k12 * b
    new_b = 0.5 * (((1 - k11) * b - k12 * d) + (-k21 * a + (1 - k22) * b))
    new_d = -k21 * b + (1 - k22) * d
    # Noise samples of the trusted, noisy channels, with the prediction's own variance taken out.
    noisy = noise_mask(params)[POSITION_INDEX]
    positions, velocities = SOURCE_CHANNELS if config.relative else NOISE_CHANNELS[config.noise_from]
    w_pos, w_vel = positions * noisy, velocities * noisy
    samples = w_pos * (innov_p**2 - a) + w_vel * (innov_v**2 - d)
    if config.relative:  # per source, the camera's per square metre of range
        samples = samples / jnp.where(_PER_RANGE, camera_range(state.mean) ** 2, 1.0)[:, None]
    corrected = KalmanState(mean=mean, cov=jnp.stack([new_a, new_b, new_d], axis=-1), last_obs=obs,
                            noise_sum=state.noise_sum + samples.sum(-1),
                            noise_count=state.noise_count + w_pos.sum(-1) + w_vel.sum(-1),
                            disturbance=state.disturbance, disturbance_cov=state.disturbance_cov)
    if config.disturbance_std is not None:
        corrected = _correct_uav_xy(corrected, state, innov_p[:2], innov_v[:2], r_pos[:2], r_vel[:2])
    if config.relative:  # the platform placed back from the UAV's estimate, fresh or held
        fused = _fused_where_fresh(state, corrected, obs, w_pos + w_vel, samples)
        return fused.replace(mean=fused.mean.at[6:9].set(fused.mean[0:3] + fused.mean[6:9] - state.mean[0:3]))
    if config.hold_per_source:
        return _fused_where_fresh(state, corrected, obs, w_pos + w_vel, samples)
    held = jnp.all(obs == state.last_obs)
    return jax.tree.map(lambda kept, new: jnp.where(held, kept, new), state, corrected)


def _fused_where_fresh(prior: KalmanState, corrected: KalmanState, obs, weights, samples) -> KalmanState:
    """The correction for the sources whose values changed, the prior for those held; only fresh
    sources' innovations feed the noise estimate (`weights` and `samples` per filter, (6,), or per
    source and filter, (4, 6))."""
    fresh = jnp.stack([jnp.any(obs[:6] != prior.last_obs[:6]), jnp.any(obs[6:] != prior.last_obs[6:])])
    value, per_filter = jnp.repeat(fresh, 6), jnp.repeat(fresh, 3)  # Eq. 1 order; the six filters
    return corrected.replace(
        mean=jnp.where(value, corrected.mean, prior.mean), cov=jnp.where(per_filter[:, None], corrected.cov, prior.cov),
        noise_sum=prior.noise_sum + (per_filter * samples).sum(-1),
        noise_count=prior.noise_count + (per_filter * weights).sum(-1),
        disturbance=jnp.where(fresh[0], corrected.disturbance, prior.disturbance),
        disturbance_cov=jnp.where(fresh[0], corrected.disturbance_cov, prior.disturbance_cov))


def _correct_uav_xy(corrected: KalmanState, prior: KalmanState, innov_p, innov_v, r_pos, r_vel) -> KalmanState:
    """The UAV's x and y corrected with their disturbance state: K = P H^T S^-1, H = [I2 0]."""
    full = _uav_xy_cov(prior.cov, prior.disturbance_cov)  # (2, 3, 3)
    s00, s01, s11 = full[:, 0, 0] + r_pos, full[:, 0, 1], full[:, 1, 1] + r_vel
    det = s00 * s11 - s01 * s01
    s_inv = jnp.stack([jnp.stack([s11, -s01], -1), jnp.stack([-s01, s00], -1)], -2) / det[:, None, None]
    gain = full[:, :, :2] @ s_inv  # (2, 3, 2)
    step = gain @ jnp.stack([innov_p, innov_v], -1)[..., None]  # (2, 3, 1)
    mean = corrected.mean.at[0:2].set(prior.mean[0:2] + step[:, 0, 0])
    mean = mean.at[3:5].set(prior.mean[3:5] + step[:, 1, 0])
    full = full - gain @ full[:, :2, :]  # (I - K H) P
    disturbance = prior.disturbance.at[:2].add(step[:, 2, 0])
    return _with_uav_xy_cov(corrected.replace(mean=mean, disturbance=disturbance), full)


def correct_with_range(state: KalmanState, height, config: KalmanConfig) -> KalmanState:
    """The UAV's z (position, velocity) corrected by the rangefinder's height (H = [1, 0]); every step,
    since a rangefinder's reading is never held."""
    a, b, d = state.cov[2, 0], state.cov[2, 1], state.cov[2, 2]
    innov, var = height - state.mean[2], config.range_noise_std**2
    k_pos, k_vel = a / (a + var), b / (a + var)
    mean = state.mean.at[2].add(k_pos * innov).at[5].add(k_vel * innov)
    cov = state.cov.at[2].set(jnp.stack([(1 - k_pos) * a, (1 - k_pos) * b, d - k_vel * b]))
    return state.replace(mean=mean, cov=cov)


def kalman_step(state: KalmanState, command, obs, params: EnvParams, config: KalmanConfig = KalmanConfig()):
    """Predict with the command (and the accelerometer's reading), then correct with the
    observation that followed it (and the rangefinder's height)."""
    accel = obs[OBS_SIZE:OBS_SIZE + ACCEL_SIZE] if config.accelerometer else None
    state = kalman_correct(kalman_predict(state, command, params, config, accel), obs, params, config)
    return correct_with_range(state, obs[RANGE_INDEX], config) if config.rangefinder else state
