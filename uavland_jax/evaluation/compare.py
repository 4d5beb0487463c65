"""The paper's comparison of methods (Fig. 10: landing on a platform moving in a straight line at
3 m/s) and its landing experiment (Table 5: four trajectories), for any set of controllers, in
one table with the paper's numbers beside ours."""

from __future__ import annotations

from typing import Callable

from uavland_jax.env import PAPER_TRAJECTORIES, EnvParams
from uavland_jax.evaluation.cells import Cell, add, summary
from uavland_jax.evaluation.paper import paper_results
from uavland_jax.evaluation.protocols import Condition, Evaluator, landing_summary
from uavland_jax.evaluation.report import PAPER, Table, _outcomes
from uavland_jax.evaluation.seeds import over_seeds

FIG10_SPEED = 3.0  # m/s, the platform's straight-line speed in Fig. 10
# The paper's methods: (label, key in Fig. 10, key in Table 5).
_PAPER_ROWS = [("proposed (hybrid DDPG)", "proposed", "policy"), ("DDPG two-dimensional", "ddpg_2d", None),
               ("DQN-single", "dqn_single", None), ("DQN-multi", "dqn_multi", None), ("PID", None, "pid")]


def compare(controllers: dict[str, Callable], episodes: int, seed: int, sigmas=(0.0, 2.0),
            env_params: EnvParams | None = None, mesh=None, rows: dict[str, list[str]] | None = None) -> dict:
    """Landing summaries: results["fig10"][name] and results["landing"][name][trajectory][sigma];
    results["rows"]: the table's rows, each its controllers, one a seed (default: one a row)."""
    base = env_params or EnvParams()
    fig10_line = base.replace(linear_speed=(FIG10_SPEED, FIG10_SPEED))
    line = Evaluator(controllers, episodes, seed, ("linear",), fig10_line, mesh)
    four = Evaluator(controllers, episodes, seed, PAPER_TRAJECTORIES, base, mesh)
    results = {"fig10": {}, "landing": {}, "sigmas": list(sigmas), "episodes": episodes, "seed": seed,
               "rows": rows or {name: [name] for name in controllers}}
    for name in controllers:
        metrics, _ = line.run(name, Condition("landing", 0.0))
        results["fig10"][name] = landing_summary(metrics)
        for sigma in sigmas:
            metrics, _ = four.run(name, Condition("landing", sigma))
            for trajectory, m in four.per_trajectory(metrics).items():
                add(results, Cell("landing", name, trajectory, sigma, None, landing_summary(m)))
    return results


def row_cell(results: dict, names: list[str], section: str, trajectory: str | None = None,
             sigma: float | None = None) -> dict:
    """One row's cell over its seeds (evaluation.seeds.over_seeds)."""
    summaries = [results["fig10"][n] if section == "fig10" else summary(results, section, n, trajectory, sigma)
                 for n in names]
    return over_seeds(summaries)


def _seed_outcomes(cell: dict) -> str:
    """One seed: its success [Wilson interval] / crash / timeout; several: the median seed's
    success / crash / timeout [the worst seed's success]."""
    if len(cell["seeds"]) == 1:
        return _outcomes(cell["median_seed"])
    s = cell["median_seed"]
    return f"{s['success_rate']:.1f} / {s['crash_rate']:.1f} / {s['timeout_rate']:.1f} [{cell['worst']:.1f}]"


def comparison_table(results: dict, train_seconds: dict[str, float | None]) -> Table:
    """One row per controller over its seeds (with its training wall time, all seeds together, where
    it has one), then the paper's."""
    sigmas = [float(s) for s in results["sigmas"]]
    header = ["controller", "source", "seeds", f"Fig. 10: line at {FIG10_SPEED:g} m/s"]
    header += [f"{t} sigma {s:g}" for s in sigmas for t in PAPER_TRAJECTORIES] + ["training (s)"]
    rows = []
    for name, names in results["rows"].items():
        cells = [_seed_outcomes(row_cell(results, names, "landing", t, s)) for s in sigmas for t in PAPER_TRAJECTORIES]
        seconds = train_seconds.get(name)
        rows.append([name, "ours", str(len(names)), _seed_outcomes(row_cell(results, names, "fig10")), *cells,
                     "-" if seconds is None else f"{seconds:.0f}"])
    paper = paper_results()
    fig10, table5 = paper["fig10_landing_line_3ms"], paper["table5_landing"]
    for label, fig10_key, table5_key in _PAPER_ROWS:
        landing = table5[table5_key] if table5_key else None  # sigma 0 only
        cells = [f"{landing[i]:g}" if landing and s == 0.0 else ""
                 for s in sigmas for i in range(len(PAPER_TRAJECTORIES))]
        rows.append([label, PAPER, "", f"{fig10[fig10_key]:g}" if fig10_key else "", *cells, ""])
    return Table("comparison", f"Landing success / crash / timeout (%) of every controller, {results['episodes']} "
                 "episodes a cell: one seed with its 99.7 % Wilson interval, several as the median seed with the worst "
                 "seed's success [in brackets]; the paper's Fig. 10 and Table 5 (landing success, 100 episodes) beside",
                 header, rows)
