"""Watch an episode: a GIF of one seeded episode flown by each controller side by side (eval.py
--animate). Each column is a controller: the top view (the platform's path, the UAV, where the
sensor says the platform is) above the UAV's height over time, with the held readings (the
intermittent window and dropouts: a reading bitwise equal to the one before) shaded."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # files only, no screen
import matplotlib.pyplot as plt  # noqa: E402
from PIL import Image  # noqa: E402

from uavland_jax.files import replaced  # noqa: E402

FRAME_STEP = 4  # env steps a frame: 5 frames a simulated second
FPS = 5  # so the GIF plays in real time
SIZE, DPI = (4.0, 5.0), 60  # inches a controller's column, and pixels an inch


def episode_end(records: dict, episode: int) -> int:
    """The row of the episode's last step (its first `done`), or the last row."""
    done = np.asarray(records["done"])[1:, episode] > 0
    return int(np.argmax(done)) + 1 if done.any() else len(records["done"]) - 1


def held_readings(obs: np.ndarray) -> np.ndarray:
    """Per row, whether the reading repeats the one before it (the sensor did not update)."""
    return np.concatenate([[False], np.all(obs[1:] == obs[:-1], axis=-1)])


def runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(first, stop) of each run of true flags."""
    edges = np.diff(np.concatenate([[0], flags.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def outcome(records: dict, episode: int, end: int) -> str:
    if records["success"][end, episode] > 0:
        return "landed"
    return "crashed" if records["crash"][end, episode] > 0 else "in the air"


def animate_episode(records: dict[str, dict], episode: int, title: str, path: Path, dt: float) -> int:
    """Writes the GIF of `episode` (a column of the dumped records of each controller, the same
    episode for every one, dt seconds a step) to `path`; returns its number of frames."""
    names = list(records)
    ends = {name: episode_end(r, episode) for name, r in records.items()}
    last = max(ends.values())
    frames = list(range(0, last + 1, FRAME_STEP)) + ([last] if last % FRAME_STEP else [])
    fig, axes = plt.subplots(2, len(names), figsize=(SIZE[0] * len(names), SIZE[1]), dpi=DPI, squeeze=False,
                             gridspec_kw=dict(height_ratios=(3, 2)))
    artists = []
    for column, name in enumerate(names):
        r = records[name]
        uav, plat, obs = (np.asarray(r[k])[:, episode] for k in ("uav_pos", "plat_pos", "obs"))
        end = ends[name]
        top, height = axes[0, column], axes[1, column]
        span = np.concatenate([uav[: end + 1, :2], plat[: end + 1, :2]])
        centre, reach = span.mean(0), max(np.ptp(span, 0).max() / 2 + 1.0, 3.0)
        top.set(xlim=(centre[0] - reach, centre[0] + reach), ylim=(centre[1] - reach, centre[1] + reach),
                aspect="equal", xlabel="x (m)", ylabel="y (m)",
                title=f"{name}: {outcome(r, episode, end)} at {end * dt:.1f} s")
        top.plot(plat[: end + 1, 0], plat[: end + 1, 1], color="0.7", lw=1)
        held = held_readings(obs)
        time = np.arange(len(uav)) * dt
        for first, stop in runs(held[: end + 1]):
            height.axvspan(time[first] - dt / 2, time[stop - 1] + dt / 2, color="0.85", lw=0)
        above = uav[:, 2] - plat[:, 2]  # the UAV's height over the platform
        height.set(xlim=(0, last * dt), ylim=(0, max(6.0, above[: end + 1].max() + 0.5)),
                   xlabel="t (s; shaded: held readings)", ylabel="height (m)")
        height.plot(time[: end + 1], above[: end + 1], color="0.7", lw=1)
        artists.append(dict(
            uav=top.plot([], [], "o", color="tab:blue", label="UAV")[0],
            plat=top.plot([], [], "s", color="k", ms=8, label="platform")[0],
            seen=top.plot([], [], "x", color="tab:red", label="platform, as read")[0],
            trail=top.plot([], [], "-", color="tab:blue", lw=1)[0],
            curve=height.plot([], [], "-", color="tab:blue", lw=2)[0],
            data=(uav, plat, obs, end, time, above)))
    axes[0, 0].legend(loc="best", fontsize=7, framealpha=0.6)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    moving = [a[k] for a in artists for k in ("uav", "plat", "seen", "trail", "curve")]
    for artist in moving:
        artist.set_animated(True)  # drawn on each frame over the still background, not with it
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for step in frames:
        canvas.restore_region(background)
        for a in artists:
            uav, plat, obs, end, time, above = a["data"]
            t = min(step, end)
            a["uav"].set_data([uav[t, 0]], [uav[t, 1]])
            a["plat"].set_data([plat[t, 0]], [plat[t, 1]])
            a["seen"].set_data([obs[t, 6]], [obs[t, 7]])
            a["trail"].set_data(uav[: t + 1, 0], uav[: t + 1, 1])
            a["curve"].set_data(time[: t + 1], above[: t + 1])
        for artist in moving:
            artist.axes.draw_artist(artist)
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
    plt.close(fig)
    with replaced(path) as tmp:
        images[0].save(tmp, save_all=True, append_images=images[1:], duration=round(1000 / FPS), loop=0)
    return len(frames)
