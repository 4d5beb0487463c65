"""What a training run shows and keeps: a live progress bar, metrics.jsonl and TensorBoard."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from tensorboardX import SummaryWriter


class RunLog:
    """Appends one JSON object per line to run_dir/metrics.jsonl and the same scalars to
    TensorBoard (run_dir/tb), both keyed by env steps."""

    def __init__(self, run_dir: Path):
        self._jsonl = open(Path(run_dir) / "metrics.jsonl", "a")
        self._tb = SummaryWriter(str(Path(run_dir) / "tb"))

    def write(self, record: dict) -> None:
        self._jsonl.write(json.dumps(record) + "\n")
        self._jsonl.flush()
        for name, value in record.items():
            if name != "env_steps":
                self._tb.add_scalar(name, value, record["env_steps"])

    def close(self) -> None:
        self._jsonl.close()
        self._tb.close()


class Silent:
    """The log and the bar of a process that shows and keeps nothing (not process 0 of a run)."""

    def write(self, record: dict) -> None:
        pass

    update = write

    def stop(self) -> None:
        pass

    close = stop


class _Bar:
    def __init__(self, progress: Progress, task):
        self._progress, self._task = progress, task

    def update(self, record: dict) -> None:
        landing = [v for k, v in record.items() if k.startswith("eval/landing") and k.endswith("sigma0")]
        self._progress.update(
            self._task, completed=record["env_steps"], rate=f"{record['steps_per_s']:.3g}",
            ret=f"{record['episode_return']:.1f}", land=f"{100 * record['train_landing']:.0f}",
            eval=(f"{min(landing):.0f}" if landing else self._progress.tasks[0].fields["eval"]))

    def stop(self) -> None:
        self._progress.stop()


@contextlib.contextmanager
def progress_bar(total: int, completed: int = 0):
    """Env steps done, steps/s, mean episode return and landing (training episodes, with
    exploration), and the worst trajectory's greedy landing at sigma 0 from the last evaluation."""
    progress = Progress(
        TextColumn("train"), BarColumn(), MofNCompleteColumn(), TextColumn("env steps"),
        TextColumn("{task.fields[rate]} steps/s  return {task.fields[ret]}  landing {task.fields[land]} %"),
        TextColumn("eval sigma0 min {task.fields[eval]} %"), TimeElapsedColumn())
    with progress:
        task = progress.add_task("train", total=total, completed=completed, rate="-", ret="-", land="-", eval="-")
        yield _Bar(progress, task)
