"""The env in NumPy, the baseline that benchmarks/throughput.py times ours against: vectorised over
envs as a careful NumPy user would write it (`NumpyEnvs`), and one env at a time in the style of a
Gymnasium env (`GymStyleEnv`, the same functions on batches of one).

It follows uavland_jax.env step for step (same counter-based random numbers, same float32
arithmetic, Table 2 inside the env as with action_dims=2) so that a test can check that the
three agree; latency is left out (the benchmark runs without it).
"""

from __future__ import annotations

import numpy as np
from scipy.special import erfinv

from uavland_jax.env.params import LANDING, TASKS, EnvParams

F = np.float32
_GOLDEN = np.uint32(0x9E3779B9)
_RESET_COUNTER = np.uint32(0xFFFFFFFF)
_TRAJECTORY_IDS = {"linear": 0, "circular": 1, "random1": 2, "random2": 3}


def hash32(x):
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(0x7FEB352D)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(0x846CA68B)
    return x ^ (x >> np.uint32(16))


def uniforms(seed, counter, n):
    """(envs, n) U(0, 1) draws, as uavland_jax.env.random.uniforms; `counter` is one or per env."""
    with np.errstate(over="ignore"):
        base = hash32(seed ^ (np.asarray(counter, np.uint32) * _GOLDEN))
        bits = hash32(base[:, None] + np.arange(n, dtype=np.uint32))
    return ((bits >> np.uint32(9)).astype(F) + F(0.5)) * F(2.0**-23)


def normal(u):
    return F(np.sqrt(2.0)) * erfinv(F(2.0) * u - F(1.0)).astype(F)


class NumpyEnvs:
    """N envs stepped together with NumPy arrays (rows are envs)."""

    def __init__(self, params: EnvParams):
        if params.latency_steps or params.action_dims != 2 or params.per_source_sensing:
            raise ValueError("the NumPy reference covers latency_steps=0, action_dims=2 and the paper's sensor")
        self.p = params
        self.kinds = np.array([_TRAJECTORY_IDS[name] for name in params.trajectory])
        self.mix_noise = np.array(params.noise_std, F)
        self.mix_window = np.array(params.window_len, np.int32)
        self.mix_task = np.array([TASKS.index(m) for m in params.task], np.int32)
        self.half = np.array(params.half_arena, F)
        low, high = params.vz_up_limits
        self.v_low = np.array([-params.uav_vxy_max, -params.uav_vxy_max, low], F)
        self.v_high = np.array([params.uav_vxy_max, params.uav_vxy_max, high], F)
        mask = 1.0 if params.noise_on_uav else 0.0
        self.noise_mask = np.array([mask] * 6 + [1.0] * 6, F)

    # Reset.
    def reset(self, seeds):
        p, n = self.p, len(seeds)
        self.seed = np.asarray(seeds, np.uint32)
        u = uniforms(self.seed, _RESET_COUNTER, 13)
        pick = lambda values, x: values[np.minimum((x * len(values)).astype(np.int32), len(values) - 1)]  # noqa: E731
        self.kind = self.kinds[pick(np.arange(len(self.kinds)), u[:, 0])]
        self.noise = pick(self.mix_noise, u[:, 1])
        self.window_len = pick(self.mix_window, u[:, 2])
        self.task = pick(self.mix_task, u[:, 12])
        slots = p.max_steps - self.window_len
        slots = np.where(self.task == LANDING, np.minimum(slots, p.landing_window_latest), slots)
        self.window_start = 1 + np.minimum((u[:, 3] * slots).astype(np.int32), slots - 1)
        spawn = (F(2) * u[:, 4:6] - F(1)) * (self.half - F(p.spawn_margin))
        pos, vel, self.aux = self._trajectory_init(u[:, 6:10], spawn)
        pos = np.clip(pos, -self.half, self.half)
        vel = np.clip(vel, F(-p.platform_v_max), F(p.platform_v_max))
        radius = F(p.init_offset_max) * np.sqrt(u[:, 10])
        angle = F(2 * np.pi) * u[:, 11]
        offset = radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
        self.uav_pos = np.concatenate([pos + offset, np.full((n, 1), p.start_altitude, F)], -1)
        self.uav_vel = np.zeros((n, 3), F)
        self.plat_pos, self.plat_vel = _ground(pos), _ground(vel)
        self.step_index = np.zeros(n, np.int32)
        self.obs = self._reading(normal(uniforms(self.seed, 0, 12)))
        return self.obs

    def _trajectory_init(self, u, pos):
        p, n = self.p, len(u)
        vel, aux = np.zeros((n, 2), F), np.zeros((n, 8), F)
        out_pos = pos.copy()
        lin = self.kind == 0
        heading = F(2 * np.pi) * u[lin, 0]
        speed = _lerp(u[lin, 1], p.linear_speed)
        vel[lin] = speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
        c = self.kind == 1
        radius, speed = _lerp(u[c, 0], p.circle_radius), _lerp(u[c, 1], p.circle_speed)
        direction = np.where(u[c, 2] < 0.5, F(-1), F(1))
        room = self.half - radius[:, None] - F(0.5)
        centre = np.clip(pos[c], -room, room)
        phase = F(2 * np.pi) * u[c, 3]
        turn = direction * speed / radius * F(p.dt)
        unit = np.stack([np.cos(phase), np.sin(phase)], -1)
        aux[c] = np.concatenate([centre, radius[:, None], unit, np.stack([np.cos(turn), np.sin(turn)], -1),
                                 np.zeros((c.sum(), 1), F)], -1)
        out_pos[c] = centre + radius[:, None] * unit
        vel[c] = (direction * speed)[:, None] * np.stack([-unit[:, 1], unit[:, 0]], -1)
        r1 = self.kind == 2
        vel[r1] = F(p.platform_v_max) * (F(2) * u[r1, :2] - F(1))
        aux[r1, :2] = vel[r1]
        r2 = self.kind == 3
        vel[r2] = F(p.platform_v_max) * (F(2) * u[r2, :2] - F(1))
        return out_pos, vel, aux

    # Step.
    def step(self, action):
        p = self.p
        action = np.clip(np.nan_to_num(np.asarray(action, F), nan=0.0, posinf=1.0, neginf=-1.0), -1, 1)
        height, dist = self.obs[:, 2] - self.obs[:, 8], _hdist(self.obs[:, 0:3], self.obs[:, 6:9])
        vz = np.where(self.task == LANDING, self._landing_vz(height, dist), F(0))
        command = np.concatenate([action[:, :2] * F(p.uav_vxy_max), vz[:, None]], -1)
        self._uav_step(command)
        self.step_index = self.step_index + 1
        u = uniforms(self.seed, self.step_index, 16)
        plat_v2 = self._trajectory_step(u[:, 12:15])
        self._platform_step(plat_v2)
        hold = ((self.step_index >= self.window_start) & (self.step_index < self.window_start + self.window_len)) | (
            u[:, 15] < F(p.dropout_prob))
        reading = self._reading(normal(u[:, :12]))
        self.obs = np.where(hold[:, None], self.obs, reading)
        dist, height = _hdist(self.uav_pos, self.plat_pos), self.uav_pos[:, 2] - self.plat_pos[:, 2]
        landed = (height < F(p.land_height)) & (dist < F(p.land_dist))
        success = landed & (self.task == LANDING)
        crash = (height <= 0) & ~landed
        reward = np.where(dist > F(p.lost_dist), F(-10), np.where(dist < F(p.land_dist), F(10), F(-0.1) * dist))
        done = success | crash | (self.step_index >= p.max_steps)
        return self.obs, reward, done

    def _landing_vz(self, height, dist):
        p = self.p
        descend = F(0.5) * height
        far = dist > F(4.0)
        vz = np.where(far, np.where(height > F(3.5), F(0), F(-1)), descend)
        vz = -np.where((height <= F(p.land_height)) & (dist < F(p.land_dist)), F(0), vz)  # to our frame, up
        climb_back = np.clip(F(p.start_altitude) - height, F(-1), F(1))
        vz = np.where(dist > F(p.lost_dist), climb_back, vz)
        low, high = p.vz_up_limits
        return np.clip(vz, F(low), F(high))

    def _uav_step(self, command):
        p = self.p
        command = np.clip(command, self.v_low, self.v_high)
        gain = F((1.0 - np.exp(np.float32(-p.dt / p.tau))) / p.dt)
        accel = gain * (command - self.uav_vel)
        norm = np.sqrt(np.sum(accel**2, -1, keepdims=True))
        accel = accel * np.minimum(F(1), F(p.accel_max) / np.maximum(norm, F(1e-9)))
        self.uav_vel = np.clip(self.uav_vel + accel * F(p.dt), self.v_low, self.v_high)
        pos = self.uav_pos + self.uav_vel * F(p.dt)
        pos[:, 2] = np.maximum(pos[:, 2], F(0))
        self.uav_pos = pos

    def _trajectory_step(self, u):
        p, dt = self.p, F(self.p.dt)
        pos, vel = self.plat_pos[:, :2], self.plat_vel[:, :2].copy()
        c = self.kind == 1
        aux = self.aux[c]
        unit = np.stack([aux[:, 3] * aux[:, 5] - aux[:, 4] * aux[:, 6],
                         aux[:, 4] * aux[:, 5] + aux[:, 3] * aux[:, 6]], -1)
        unit = unit / np.sqrt(np.sum(unit**2, -1, keepdims=True))
        self.aux[c, 3:5] = unit
        vel[c] = (aux[:, :2] + aux[:, 2:3] * unit - pos[c]) / dt
        r1 = self.kind == 2
        redraw = u[r1, 0] < F(p.random1_rate * p.dt)
        fresh = F(p.platform_v_max) * (F(2) * u[r1, 1:3] - F(1))
        target = _reflect(pos[r1], np.where(redraw[:, None], fresh, self.aux[r1, :2]), self.half, dt)
        change = target - vel[r1]
        norm = np.sqrt(np.sum(change**2, -1, keepdims=True))
        change = change * np.minimum(F(1), F(p.random1_accel * p.dt) / np.maximum(norm, F(1e-9)))
        self.aux[r1, :2] = target
        vel[r1] = vel[r1] + change
        r2 = self.kind == 3
        kick = F(p.random2_sigma) * F(np.sqrt(3.0 * p.dt)) * (F(2) * u[r2, :2] - F(1))
        vel[r2] = vel[r2] - F(p.random2_theta) * vel[r2] * dt + kick
        return vel

    def _platform_step(self, vel):
        p = self.p
        vel = np.clip(vel, F(-p.platform_v_max), F(p.platform_v_max))
        vel = _reflect(self.plat_pos[:, :2], vel, self.half, F(p.dt))
        pos = np.clip(self.plat_pos[:, :2] + vel * F(p.dt), -self.half, self.half)
        self.plat_pos, self.plat_vel = _ground(pos), _ground(vel)

    def _reading(self, gauss):
        truth = np.concatenate([self.uav_pos, self.uav_vel, self.plat_pos, self.plat_vel], -1)
        return truth + self.noise[:, None] * self.noise_mask * gauss


class GymStyleEnv:
    """One env, stepped from Python: reset(seed) -> obs, step(action) -> (obs, reward, done)."""

    def __init__(self, params: EnvParams):
        self._env = NumpyEnvs(params)

    def reset(self, seed: int):
        return self._env.reset(np.array([seed], np.uint32))[0]

    def step(self, action):
        obs, reward, done = self._env.step(np.asarray(action, F)[None])
        return obs[0], float(reward[0]), bool(done[0])


def _lerp(u, bounds):
    return F(bounds[0]) + F(bounds[1] - bounds[0]) * u


def _ground(xy):
    return np.concatenate([xy, np.zeros((len(xy), 1), F)], -1)


def _hdist(a, b):
    return np.sqrt(np.sum((a[:, :2] - b[:, :2]) ** 2, -1))


def _reflect(pos, vel, half, dt):
    ahead = pos + vel * dt
    vel = np.where(ahead > half, -np.abs(vel), vel)
    return np.where(ahead < -half, np.abs(vel), vel)
