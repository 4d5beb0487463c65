"""An evaluation's numbers as rows: a Cell is one summary of one controller on one trajectory
(at one sigma, in one column of a section that has them). results.json nests them
section -> controller -> trajectory [-> sigma] [-> column] -> summary; `add` writes a cell
there and `cells` reads a section back as rows, so no other code spells the nesting or the
sigma's key."""

from __future__ import annotations

from typing import Iterator, NamedTuple

POLICY = "policy"  # the name of the first evaluated policy (a checkpoint's or an exported one's)


class Cell(NamedTuple):
    section: str  # "landing_noise", "noise", "landing_wind", ...
    controller: str
    trajectory: str
    sigma: float | None  # None in the sections without a sigma axis (Table 3, 4 and 5)
    column: str | None  # the disturbance sections' wind speed or vehicle; None elsewhere
    summary: dict  # metrics.landing_summary's or tracking_summary's


def sigma_key(sigma: float) -> str:
    """How results.json names a sigma ("2.0")."""
    return str(float(sigma))


def add(results: dict, cell: Cell) -> None:
    """Writes `cell` into results.json's nesting."""
    node = results.setdefault(cell.section, {}).setdefault(cell.controller, {})
    keys = [cell.trajectory]
    if cell.sigma is not None:
        keys.append(sigma_key(cell.sigma))
    if cell.column is not None:
        keys.append(cell.column)
    for key in keys[:-1]:
        node = node.setdefault(key, {})
    node[keys[-1]] = cell.summary


def cells(results: dict, section: str) -> Iterator[Cell]:
    """The rows of one section, in the order they were written."""
    for controller, per_trajectory in results[section].items():
        for trajectory, node in per_trajectory.items():
            if _is_summary(node):
                yield Cell(section, controller, trajectory, None, None, node)
                continue
            for sigma, inner in node.items():
                if _is_summary(inner):
                    yield Cell(section, controller, trajectory, float(sigma), None, inner)
                    continue
                for column, summary in inner.items():
                    yield Cell(section, controller, trajectory, float(sigma), column, summary)


def lines(results: dict, section: str) -> dict[tuple[str, str], list[Cell]]:
    """A section's cells by (controller, trajectory), in the order written, each line's by sigma."""
    grouped: dict[tuple[str, str], list[Cell]] = {}
    for cell in cells(results, section):
        grouped.setdefault((cell.controller, cell.trajectory), []).append(cell)
    return {key: sorted(line, key=lambda c: c.sigma if c.sigma is not None else -1.0)
            for key, line in grouped.items()}


def summary(results: dict, section: str, controller: str, trajectory: str, sigma: float | None = None,
            column: str | None = None) -> dict:
    """One cell's summary."""
    node = results[section][controller][trajectory]
    node = node if sigma is None else node[sigma_key(sigma)]
    return node if column is None else node[column]


def _is_summary(node: dict) -> bool:
    return "episodes" in node
