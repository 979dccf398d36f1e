"""Progress of long CLI work on stderr: the current step, shown once the work has taken :data:`DELAY` s.

:func:`step_display` gives the callback that :func:`admittance.design` (its ``progress`` parameter)
and the CLI call with the name of each step. On a terminal a transient rich status line (spinner,
title, current step) appears on stderr after :data:`DELAY` seconds and is erased
when the work ends; with ``--json``, or when stderr is not a terminal (a pipe, a file, CI), nothing
is written at all.

:func:`count_display` is the same for work counted in items (the cases of a sweep): a rich progress
bar with the count done and the time remaining, under the same rule (a terminal, not ``--json``).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["DELAY", "step_display", "count_display"]

#: Seconds of work after which the status line appears (shorter work shows nothing).
DELAY = 1.0


class _Status:
    """The callback: records the step, and shows it once the status line is up."""

    def __init__(self, console: Any, title: str) -> None:
        self.console = console
        self.title = title
        self.step = ""
        self.status: Any = None
        self.closed = False
        self.lock = threading.Lock()

    def text(self) -> str:
        return f"[bold]{self.title}[/bold]: {self.step}"

    def __call__(self, step: str) -> None:
        with self.lock:
            self.step = step
            if self.status is not None:
                self.status.update(self.text())

    def show(self) -> None:
        with self.lock:
            if not self.closed:
                self.status = self.console.status(self.text(), spinner="dots")
                self.status.start()

    def close(self) -> None:
        with self.lock:
            self.closed = True
            if self.status is not None:
                self.status.stop()
                self.status = None


def _silent(step: str) -> None:
    """A progress callback that shows nothing."""


@contextmanager
def step_display(title: str, *, enabled: bool = True) -> Iterator[Callable[[str], None]]:
    """A progress callback for the duration of the block: a status line on stderr if it is a terminal.

    Parameters
    ----------
    title
        What runs (``"design"``, ``"simulate"``), shown before the step.
    enabled
        ``False`` (``--json``) shows nothing, whatever stderr is.

    Yields
    ------
    Callable[[str], None]
        Call it with the name of each step as it starts.
    """
    if not (enabled and sys.stderr.isatty()):
        yield _silent
        return
    from rich.console import Console

    status = _Status(Console(stderr=True), title)
    timer = threading.Timer(DELAY, status.show)
    timer.daemon = True
    timer.start()
    try:
        yield status
    finally:
        timer.cancel()
        status.close()


def _no_count(n: int) -> None:
    """A count callback that shows nothing."""


@contextmanager
def count_display(title: str, total: int, *, enabled: bool | None = True) -> Iterator[Callable[[int], None]]:
    """A callback that advances a progress bar on stderr by ``n`` items, if stderr is a terminal.

    Parameters
    ----------
    title
        What is counted (``"cases"``), shown before the bar.
    total
        Number of items.
    enabled
        ``False`` (``--json``) shows nothing; ``True`` or ``None`` show the bar on a terminal.

    Yields
    ------
    Callable[[int], None]
        Call it with the number of items just finished.
    """
    if enabled is False or total <= 0 or not sys.stderr.isatty():
        yield _no_count
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn(title), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                   console=Console(stderr=True), transient=False)
    task = bar.add_task(title, total=total)
    bar.start()
    try:
        yield lambda n: bar.advance(task, n)
    finally:
        bar.stop()
