"""Progress bars on stderr (rich): a run's simulated time, and jobs of n items."""

from __future__ import annotations

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def _progress(*columns) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        *columns,
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        refresh_per_second=4,
    )


class RunProgress:
    """``progress(t, t_end, steps_per_s)`` of ``runner.run_simulation``: simulated time [s],
    steps per second and the time left."""

    def __init__(self, label: str = "run"):
        self.label = label
        self.bar = _progress(
            TextColumn("t = {task.completed:.4g}/{task.total:.4g} s"),
            TextColumn("{task.fields[rate]}"),
        )
        self.task = None

    def __call__(self, t: float, t_end: float, steps_per_s: float) -> None:
        if self.task is None:
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=t_end, rate="")
        self.bar.update(
            self.task, completed=min(t, t_end), total=t_end, rate=f"{steps_per_s:,.0f} steps/s"
        )

    def close(self) -> None:
        if self.task is not None:
            self.bar.stop()


class Counter:
    """``progress(k, n)`` of a job of n items (frames rendered, files written)."""

    def __init__(self, label: str):
        self.label = label
        self.bar = _progress(MofNCompleteColumn())
        self.task = None

    def __call__(self, k: int, n: int) -> None:
        if self.task is None:
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=n)
        self.bar.update(self.task, completed=k, total=n)
        if k >= n:
            self.close()

    def close(self) -> None:
        if self.task is not None:
            self.bar.stop()
            self.task = None
