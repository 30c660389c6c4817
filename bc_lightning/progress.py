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
        parts.append(f"{clock_text(dt)} elapsed")
        if self.done < self.total:
            parts.append(f"ETA {clock_text(eta)}")
        return ", ".join(parts)


def clock_text(s: float) -> str:
    """Seconds as ``mm:ss`` (``h:mm:ss`` from an hour on); ``?`` for NaN."""
    if s != s:  # nan
        return "?"
    s = int(s)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:02d}:{s % 60:02d}"


def _live_console():
    """The console the live bars draw on (a function, so that tests can give it a buffer)."""
    from rich.console import Console

    return Console(stderr=True)


class _ThroughConsole:
    """A stream for logging handlers while a live display runs: each record is printed by the
    display's console above the bars, whole, instead of being overdrawn by their next redraw."""

    def __init__(self, console) -> None:
        self.console = console

    def write(self, text: str) -> None:
        if text.strip():
            self.console.print(text.rstrip("\n"), markup=False, highlight=False, soft_wrap=True)

    def flush(self) -> None:
        pass


@contextmanager
def _logging_through(console) -> Iterator[None]:
    """Point the root logger's terminal handlers at ``console`` for the duration."""
    handlers = [h for h in logging.getLogger().handlers
                if type(h) is logging.StreamHandler and h.stream in (sys.stderr, sys.stdout)]
    saved = [h.setStream(_ThroughConsole(console)) for h in handlers]
    try:
        yield
    finally:
        for h, stream in zip(handlers, saved, strict=True):
            h.setStream(stream)


@contextmanager
def progress(total: int, description: str, unit: str) -> Iterator[Progress]:
    """``with progress(300, "generating Breakout", "trajectories") as p: ... p.advance(1, steps=k)``.

    On a terminal the bar is transient: once its step ends (done, failed or interrupted) it
    leaves one log line with the final count and times, and no stale bar stays on screen."""
    if not sys.stderr.isatty():
        p = Progress(total, description, unit)
        yield p
        return
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
    from rich.progress import Progress as RichProgress

    console = _live_console()
    bar = RichProgress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                       TextColumn(unit), TextColumn("{task.fields[steps]}"), TimeElapsedColumn(),
                       TextColumn("ETA"), TimeRemainingColumn(), transient=True, console=console)
    task = bar.add_task(description, total=total, steps="")
    p = Progress(total, description, unit, bar, task)
    try:
        with _logging_through(console), bar:  # the handlers first: the live display replaces sys.stderr
            yield p
    finally:
        log.info("%s: %s", description, p.status())
