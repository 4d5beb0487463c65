"""Tables of an evaluation (markdown on the terminal, CSV on disk) beside the paper's numbers,
and the atomic writing of results files."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
from pathlib import Path

from uavland_jax.evaluation.cells import POLICY, cells, lines, summary
from uavland_jax.evaluation.paper import paper_results
from uavland_jax.files import write_atomically

PAPER = "paper (MORSE)"
_PAPER_NAME = {POLICY: "proposed", "pid": "PID"}


@dataclasses.dataclass
class Table:
    name: str  # file stem of its CSV
    title: str
    header: list
    rows: list

    def markdown(self) -> str:
        lines = [f"### {self.title}", "", "| " + " | ".join(self.header) + " |",
                 "|" + "|".join("---" if i < 2 else "---:" for i in range(len(self.header))) + "|"]
        lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in self.rows]
        return "\n".join(lines)

    def csv(self) -> str:
        out = io.StringIO()
        writer = csv.writer(out)
        writer.writerow(self.header)
        writer.writerows(self.rows)
        return out.getvalue()


def _ci(s, name):
    return f"{s[name]:.2f} ± {(s[f'{name}_ci_high'] - s[f'{name}_ci_low']) / 2:.2f}"


def _rate(s):
    return f"{s['success_rate']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}]"


def _outcomes(s):
    """Landing success [Wilson interval] / crash / timeout (%) in one cell (and the episodes whose
    platform went non-finite, where there were any)."""
    invalid = f" / {s['platform_invalid_rate']:.1f} invalid platform" if s.get("platform_invalid_rate") else ""
    return f"{_rate(s)} / {s['crash_rate']:.1f} / {s['timeout_rate']:.1f}{invalid}"


def _paper_pm(pair):
    return f"{pair[0]:g} ± {pair[1]:g}"


IN_VIEW = "in view (%)"  # a column only where a camera saw the platform: the share of steps it did (Table 4's)


def _any_in_view(summaries) -> bool:
    return any("in_view" in s for s in summaries)


def _in_view_cells(s: dict, seen: bool) -> list[str]:
    return [f"{s['in_view']:.1f}" if "in_view" in s else ""] * seen


def tracking_table(results: dict, section: str, paper_table: str | None, name: str, title: str) -> Table:
    seen = _any_in_view(cell.summary for cell in cells(results, section))
    header = ["trajectory", "controller", "RMSE x (m)", "RMSE y (m)", "TSR (%)"] + [IN_VIEW] * seen + ["episodes"]
    paper = paper_results()
    rows = []
    for _, controller, trajectory, _, _, s in cells(results, section):
        rows.append([trajectory, controller, _ci(s, "rmse_x"), _ci(s, "rmse_y"), _ci(s, "tsr"),
                     *_in_view_cells(s, seen), s["episodes"]])
        if paper_table and controller in _PAPER_NAME and trajectory in paper["trajectories"]:
            t = paper["trajectories"].index(trajectory)
            p = paper[paper_table][controller]
            rows.append([trajectory, f"{PAPER}, {_PAPER_NAME[controller]}", f"{p['rmse_x'][t]:g}",
                         f"{p['rmse_y'][t]:g}", f"{p['tsr'][t]:g}"] + [""] * seen + [""])
    return Table(name, title, header, rows)


SUCCESS = "landing success (%) [99.7 % Wilson]"


INVALID = "invalid platform (%)"  # a column only where some episode's platform went non-finite


def _outcome_cells(s: dict, invalid: bool) -> list[str]:
    """Success [interval], crash and timeout rates of a landing summary (and the invalid-platform rate)."""
    return [_rate(s), f"{s['crash_rate']:.1f}", f"{s['timeout_rate']:.1f}"] + \
        [f"{s.get('platform_invalid_rate', 0.0):.1f}"] * invalid


def _any_invalid(summaries) -> bool:
    return any(s.get("platform_invalid_rate", 0.0) > 0 for s in summaries)


def landing_table(results: dict, section: str, name: str, title: str, with_paper: bool) -> Table:
    summaries = [cell.summary for cell in cells(results, section)]
    invalid, seen = _any_invalid(summaries), _any_in_view(summaries)
    header = (["trajectory", "controller", SUCCESS, "crashes (%)", "timeouts (%)"] + [INVALID] * invalid
              + [IN_VIEW] * seen + ["episodes"])
    paper = paper_results()
    rows = []
    for _, controller, trajectory, _, _, s in cells(results, section):
        rows.append([trajectory, controller, *_outcome_cells(s, invalid), *_in_view_cells(s, seen), s["episodes"]])
        if with_paper and controller in _PAPER_NAME and trajectory in paper["trajectories"]:
            t = paper["trajectories"].index(trajectory)
            published = paper["table5_landing"]
            rows.append([trajectory, f"{PAPER}, {_PAPER_NAME[controller]}", f"{published[controller][t]:g}", "", ""]
                        + [""] * (invalid + seen) + [published["episodes"]])
    return Table(name, title, header, rows)


def noise_table(results: dict, metric: str, paper_table: str | None, name: str, title: str,
                section: str = "noise") -> Table:
    paper = paper_results()
    sigmas = sorted({cell.sigma for cell in cells(results, section)})
    header = ["trajectory", "controller"] + [f"sigma {s:g}" for s in sigmas]
    rows = []
    for controller, trajectory in lines(results, section):
        rows.append([trajectory, controller] + [_ci(summary(results, section, controller, trajectory, s), metric)
                                                for s in sigmas])
        if paper_table and controller in _PAPER_NAME and trajectory in paper["trajectories"]:
            published = paper[paper_table][controller][trajectory]
            row = [_paper_pm(published[paper["sigmas"].index(s)]) if s in paper["sigmas"] else "" for s in sigmas]
            rows.append([trajectory, f"{PAPER}, {_PAPER_NAME[controller]}"] + row)
    return Table(name, title, header, rows)


def landing_noise_table(results: dict, section: str, name: str, title: str, window: bool = False) -> Table:
    """One row per (trajectory, controller, sigma): success, crash and timeout rates; with
    `window`, the share of episodes that lived to their window's first held reading."""
    invalid = _any_invalid(cell.summary for cell in cells(results, section))
    header = ["trajectory", "controller", "sigma", SUCCESS, "crashes (%)", "timeouts (%)"] + [INVALID] * invalid
    header += ["window seen (%)"] * window + ["episodes"]
    rows = []
    for line in lines(results, section).values():
        for _, controller, trajectory, sigma, _, s in line:
            row = [trajectory, controller, f"{sigma:g}", *_outcome_cells(s, invalid)]
            rows.append(row + [f"{s['window_seen_rate']:.1f}"] * window + [s["episodes"]])
    return Table(name, title, header, rows)


def all_tables(results: dict) -> list[Table]:
    window = results["meta"]["window_len"]
    tables = [
        tracking_table(results, "tracking", "table3_tracking", "table3_tracking",
                       "Table 3: tracking at sigma 0 (altitude held at 5 m), mean ± 99.7 % interval"),
        tracking_table(results, "intermittent", "table4_intermittent", "table4_intermittent",
                       f"Table 4: tracking with an intermittent window of L = {window} steps, sigma 0"),
        landing_table(results, "landing", "table5_landing", "Table 5: landing success at sigma 0", True),
        noise_table(results, "rmse_x", "tableA2_rmse_x", "tableA2_rmse_x",
                    "Table A2 / Fig. 8a: tracking RMSE x (m) under sensor noise"),
        noise_table(results, "rmse_y", "tableA3_rmse_y", "tableA3_rmse_y",
                    "Table A3 / Fig. 8b: tracking RMSE y (m) under sensor noise"),
        noise_table(results, "tsr", "tableA4_tsr", "tableA4_tsr", "Table A4 / Fig. 8c: TSR (%) under sensor noise"),
        landing_noise_table(results, "landing_noise", "landing_noise", "Beyond the paper: landing under sensor noise"),
        landing_noise_table(results, "landing_intermittent", "landing_intermittent",
                            f"Beyond the paper: landing with an intermittent window of L = {window} steps "
                            f"(starting in the first {results['meta']['landing_window_latest']} steps) "
                            "under sensor noise",
                            window=True),
    ]
    if results.get("width"):
        tables.append(width_table(results))
    return tables


def width_table(results: dict) -> Table:
    """Table A5: the TSR noise sweep per checkpoint; the paper's rows (random2) for its widths."""
    table = noise_table({"width": results["width"]}, "tsr", None, "tableA5_width",
                        "Table A5: TSR (%) under sensor noise, one row per checkpoint", section="width")
    paper = paper_results()
    sigmas = [float(h.split()[1]) for h in table.header[2:]]
    widths = {label.split(":")[0].split()[-1] for label in results["width"]}  # labels read "hidden H: path"
    for width in sorted(widths & set(paper["tableA5_width"]), key=int):
        published = paper["tableA5_width"][width]["tsr"]
        row = [_paper_pm(published[paper["sigmas"].index(s)]) if s in paper["sigmas"] else "" for s in sigmas]
        table.rows.append(["random2", f"{PAPER}, proposed, width {width}"] + row)
    return table


def write_results(out: Path, results: dict, tables: list[Table], name: str = "results.json") -> None:
    out.mkdir(parents=True, exist_ok=True)
    for table in tables:
        write_atomically(out / f"{table.name}.csv", table.csv())
    write_atomically(out / name, json.dumps(results, indent=1))
