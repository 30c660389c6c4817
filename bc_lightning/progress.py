"""Progress of the long steps (generation, Algorithm-1 evaluation, synthesis).

On a terminal: a rich progress bar with the count, the rate, the elapsed time and the ETA. In a
log file (no terminal): a log line every tenth of the work, with the same numbers, so that
batch jobs stay readable.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

log = logging.getLogger(__name__)


class Progress:
    """Counts ``done`` of ``total`` items (and optionally agent steps) and shows it."""

    def __init__(self, total: int, description: str, unit: str, bar=None, task=None) -> None:
        self.total, self.description, self.unit = int(total), description, unit
        self.done, self.steps = 0, 0
        self._bar, self._task = bar, task
        self._t0 = time.monotonic()
        self._next_log = max(self.total // 10, 1)

    def advance(self, n: int = 1, steps: int = 0) -> None:
        self.done += n
        self.steps += steps
        if self._bar is not None:
            self._bar.update(self._task, advance=n, steps=self.steps_text())
        elif self.done >= self._next_log or self.done == self.total:
            self._next_log = self.done + max(self.total // 10, 1)
            log.info("%s: %s", self.description, self.status())

    def steps_text(self) -> str:
        dt = max(time.monotonic() - self._t0, 1e-9)
        return f"{self.steps / dt:,.0f} steps/s" if self.steps else ""

    def status(self) -> str:
        """``12/300 trajectories, 4.1/s, 1,234 steps/s, 00:03 elapsed, ETA 01:10``."""
        dt = time.monotonic() - self._t0
        rate = self.done / dt if dt > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        parts = [f"{self.done}/{self.total} {self.unit}", f"{rate:.2f}/s"]
        if self.steps:
            parts.append(self.steps_text())
        parts.append(f"{_clock(dt)} elapsed")
        if self.done < self.total:
            parts.append(f"ETA {_clock(eta)}")
        return ", ".join(parts)


def _clock(s: float) -> str:
    if s != s:  # nan
        return "?"
    s = int(s)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:02d}:{s % 60:02d}"


@contextmanager
def progress(total: int, description: str, unit: str) -> Iterator[Progress]:
    """``with progress(300, "generating Breakout", "trajectories") as p: ... p.advance(1, steps=k)``."""
    if not sys.stderr.isatty():
        p = Progress(total, description, unit)
        yield p
        return
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    from rich.progress import Progress as RichProgress

    with RichProgress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                      TextColumn(unit), TextColumn("{task.fields[steps]}"), TimeElapsedColumn(),
                      TextColumn("ETA"), TimeRemainingColumn(), transient=False) as bar:
        task = bar.add_task(description, total=total, steps="")
        yield Progress(total, description, unit, bar, task)
