"""PNG figures in the manner of the paper's Fig. 7 (tracking paths), Fig. 8 (noise curves) and
Fig. 9 (landing paths), and the training run's learning curve."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no screen
import matplotlib.pyplot as plt  # noqa: E402

from uavland_jax.evaluation.cells import lines  # noqa: E402
from uavland_jax.evaluation.compare import row_cell  # noqa: E402
from uavland_jax.files import replaced  # noqa: E402


def _save(fig, path: Path) -> None:
    with replaced(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)


def tracking_paths(paths: dict, out: Path) -> None:
    """paths[controller][trajectory] = (uav_xy (T, 2), platform_xy (T, 2)), one episode each."""
    trajectories = list(next(iter(paths.values())))
    fig, axes = plt.subplots(1, len(trajectories), figsize=(4 * len(trajectories), 4), squeeze=False)
    axes = axes[0]
    for ax, trajectory in zip(axes, trajectories):
        uav, plat = next(iter(paths.values()))[trajectory]
        ax.plot(plat[:, 0], plat[:, 1], "k-", lw=2, label="platform")
        for controller, per_traj in paths.items():
            ax.plot(per_traj[trajectory][0][:, 0], per_traj[trajectory][0][:, 1], lw=1, label=f"UAV, {controller}")
        ax.set(title=trajectory, xlabel="x (m)", ylabel="y (m)", aspect="equal")
    axes[0].legend(fontsize=8)
    fig.suptitle("Tracking at 5 m, sigma 0 (as Fig. 7)")
    _save(fig, out / "fig7_tracking_paths.png")


def landing_paths(paths: dict, out: Path) -> None:
    """paths[controller][trajectory] = (uav_xyz (T, 3), platform_xyz (T, 3)) up to the episode's end."""
    trajectories = list(next(iter(paths.values())))
    fig = plt.figure(figsize=(4 * len(trajectories), 4))
    for i, trajectory in enumerate(trajectories):
        ax = fig.add_subplot(1, len(trajectories), i + 1, projection="3d")
        uav, plat = next(iter(paths.values()))[trajectory]
        ax.plot(plat[:, 0], plat[:, 1], plat[:, 2], "k-", lw=2, label="platform")
        for controller, per_traj in paths.items():
            u = per_traj[trajectory][0]
            ax.plot(u[:, 0], u[:, 1], u[:, 2], lw=1, label=f"UAV, {controller}")
        ax.set(title=trajectory, xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    fig.axes[0].legend(fontsize=8)
    fig.suptitle("Landing from 5 m, sigma 0 (as Fig. 9)")
    _save(fig, out / "fig9_landing_paths.png")


def noise_curves(results: dict, out: Path) -> None:
    """RMSE x, RMSE y and TSR against sigma, per trajectory and controller (as Fig. 8)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, (metric, label) in zip(axes, [("rmse_x", "RMSE x (m)"), ("rmse_y", "RMSE y (m)"), ("tsr", "TSR (%)")]):
        for (controller, trajectory), line in lines(results, "noise").items():
            ax.errorbar([c.sigma for c in line], [c.summary[metric] for c in line],
                        yerr=[(c.summary[f"{metric}_ci_high"] - c.summary[f"{metric}_ci_low"]) / 2 for c in line],
                        marker="o", ms=3, capsize=2, label=f"{controller}, {trajectory}")
        ax.set(xlabel="sensor noise sigma", ylabel=label)
    axes[0].legend(fontsize=7)
    fig.suptitle("Tracking under sensor noise, 99.7 % intervals (as Fig. 8)")
    _save(fig, out / "fig8_noise_curves.png")


def learning_curve(metrics_jsonl: Path, out: Path) -> bool:
    """Greedy landing success (in-training evaluation) against env steps, one line per sigma."""
    records = [json.loads(line) for line in Path(metrics_jsonl).read_text().splitlines() if line.strip()]
    evals = [r for r in records if any(k.startswith("eval/landing_") for k in r)]
    if not evals:
        return False
    keys = [k for k in evals[0] if k.startswith("eval/landing_") and not k.endswith("_std")]
    sigmas = sorted({k.rsplit("_sigma", 1)[1] for k in keys}, key=float)
    fig, ax = plt.subplots(figsize=(7, 4))
    steps = [r["env_steps"] for r in evals]
    for sigma in sigmas:
        cells = [k for k in keys if k.endswith(f"_sigma{sigma}")]
        ax.plot(steps, [sum(r[k] for k in cells) / len(cells) for r in evals], marker=".", label=f"sigma {sigma}")
    ax.set(xlabel="env steps", ylabel="landing success (%), mean over trajectories", ylim=(0, 101))
    ax.legend()
    ax.set_title("Learning curve (in-training evaluation)")
    _save(fig, out / "learning_curve.png")
    return True


def rate_errors(summaries: list[dict]) -> list[list[float]]:
    """Error bars below and above each success rate, to its Wilson interval (the interval's end
    can sit a rounding below a 100 % rate, and matplotlib refuses negative bars)."""
    return [[max(s["success_rate"] - s["ci_low"], 0.0) for s in summaries],
            [max(s["ci_high"] - s["success_rate"], 0.0) for s in summaries]]


def comparison_bars(results: dict, out: Path) -> None:
    """Fig. 10 (line at 3 m/s) and Table 5's trajectories at each sigma: one bar per row of the
    comparison (evaluation.compare.compare's results), its median seed; the error bars span a
    one-seed row's 99.7 % interval, a row of several seeds from its worst seed to its best."""
    rows = results["rows"]
    groups = [("Fig. 10", ("fig10", None, None))]
    groups += [(f"{trajectory}\nsigma {sigma:g}", ("landing", trajectory, sigma)) for sigma in results["sigmas"]
               for trajectory in next(iter(results["landing"].values()))]
    fig, ax = plt.subplots(figsize=(max(8, 1.1 * len(groups) * len(rows) / 2), 4.5))
    width = 0.8 / len(rows)
    for i, (name, names) in enumerate(rows.items()):
        xs = [g + (i - (len(rows) - 1) / 2) * width for g in range(len(groups))]
        cells = [row_cell(results, names, *where) for _, where in groups]
        rate = [c["median_seed"]["success_rate"] for c in cells]
        if len(names) == 1:
            err = rate_errors([c["median_seed"] for c in cells])
        else:
            err = [[r - c["worst"] for r, c in zip(rate, cells)], [max(c["seeds"]) - r for r, c in zip(rate, cells)]]
        ax.bar(xs, rate, width, yerr=err, capsize=2, label=name if len(names) == 1 else f"{name} ({len(names)} seeds)")
    ax.set_xticks(range(len(groups)), [g for g, _ in groups], fontsize=8)
    ax.set(ylabel="landing success (%)", ylim=(0, 105), title="Landing success of every controller (as Fig. 10)")
    ax.legend(fontsize=7, ncol=2)
    _save(fig, out / "comparison.png")


def disturbance_curves(results: dict, out: Path) -> None:
    """Landing success against the steady wind speed (one panel per sigma) and on each vehicle
    (one panel per sigma), a line per (controller, trajectory), 99.7 % intervals as error bars."""
    _success_grid(results, results["disturbances_meta"]["sigmas"],
                  [("landing_wind", "steady wind (m/s), with gusts", "", True),
                   ("landing_plant", "vehicle", "", False)],
                  "Landing under wind and on another vehicle (one line per trajectory), window on",
                  out / "disturbances.png")


def vehicle_curves(results: dict, out: Path) -> None:
    """Landing success on each vehicle, window on (upper panels) and off (lower), one panel per sigma."""
    _success_grid(results, results["vehicles_meta"]["sigmas"],
                  [("vehicles", "vehicle", ", window on", False),
                   ("vehicles_no_window", "vehicle", ", no window", False)],
                  "Landing on each vehicle, no retraining (one line per trajectory)", out / "vehicles.png")


def sensing_curves(results: dict, out: Path) -> None:
    """Landing success under each sensor suite, at the tables' sigma 0, window off."""
    _success_grid(results, [0.0], [("sensing", "sensor suite", ", window off", False)],
                  "Landing under each sensor suite (one line per trajectory)", out / "sensing.png")


def _success_grid(results: dict, sigmas: list, rows: list, title: str, path: Path) -> None:
    """One row of panels per (section, x label, panel title's tail, numeric columns), one panel per sigma."""
    fig, axes = plt.subplots(len(rows), len(sigmas), figsize=(12, 8), squeeze=False)
    for row, (section, xlabel, tail, numeric) in enumerate(rows):
        for col, sigma in enumerate(sigmas):
            _success_lines(axes[row][col], lines(results, section), sigma, numeric)
            axes[row][col].set(xlabel=xlabel, title=f"sigma {sigma:g}{tail}")
    axes[0][0].legend(fontsize=8)
    fig.subplots_adjust(hspace=0.35)  # room for the lower panels' titles under the upper x labels
    fig.suptitle(title)
    _save(fig, path)


def _success_lines(ax, by_line: dict, sigma: float, numeric: bool) -> None:
    """Success rate at `sigma` along the columns (numbers, or categories when not `numeric`), a line per
    (controller, trajectory): a colour a controller, fainter for each next trajectory."""
    controllers = list(dict.fromkeys(controller for controller, _ in by_line))
    for (controller, trajectory), line in by_line.items():
        i = controllers.index(controller)
        j = [t for c, t in by_line if c == controller].index(trajectory)
        line = [c for c in line if c.sigma == sigma]
        xs = [float(c.column) for c in line] if numeric else list(range(len(line)))
        rate = [c.summary["success_rate"] for c in line]
        ax.errorbar(xs, rate, yerr=rate_errors([c.summary for c in line]), color=f"C{i}", marker="o", ms=3,
                    capsize=2, lw=1, alpha=0.5 + 0.5 / (j + 1), label=controller if j == 0 else None)
        if not numeric:
            ax.set_xticks(range(len(line)), [c.column for c in line])
    ax.set(ylabel="landing success (%)", ylim=(0, 101))
