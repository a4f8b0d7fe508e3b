"""Console output (rich): tables and the runner's progress bar."""
from __future__ import annotations

import os
import sys
import time

from rich.console import Console
from rich.table import Table


PIPE_WIDTH = 160
"""Columns of piped output when $COLUMNS does not say."""


def width() -> int | None:
    """A terminal's own width; piped, $COLUMNS if it is a number, else ``PIPE_WIDTH``."""
    if sys.stdout.isatty():
        return None
    cols = os.environ.get("COLUMNS", "")
    return int(cols) if cols.isdigit() and int(cols) > 0 else PIPE_WIDTH


def console(stderr: bool = False) -> Console:
    """NO_COLOR (https://no-color.org), when set and not empty: no colours and no styles either."""
    plain = bool(os.environ.get("NO_COLOR"))
    return Console(stderr=stderr, soft_wrap=False, width=width(), **({"color_system": None} if plain else {}))


def table(title: str, columns, rows, *, styles=None, no_wrap=()) -> None:
    """A table of plain text (cells are never read as rich markup: a name may hold '['); the
    columns in ``no_wrap`` are never folded (run ids)."""
    from rich.markup import escape
    t = Table(title=escape(title), show_lines=False)
    for c in columns:
        t.add_column(escape(c), overflow="fold", no_wrap=c in no_wrap)
    for i, r in enumerate(rows):
        t.add_row(*[escape(str(x)) for x in r], style=(styles[i] if styles else None))
    console().print(t)


class ProgressBar:
    """A ``harness.runner.Observer`` that draws a transient rich progress bar on stderr,
    with the rate in paths per second."""

    def __init__(self):
        self.p = None

    def start(self, label: str, total: int) -> None:
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
        self.done_paths = 0
        self.t0 = time.perf_counter()
        self.p = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                          TextColumn("{task.fields[rate]}"), TimeRemainingColumn(), console=console(stderr=True),
                          transient=True)
        self.p.start()
        self.task = self.p.add_task(label, total=total, rate="")

    def advance(self, task) -> None:
        self.done_paths += task.paths
        el = time.perf_counter() - self.t0
        self.p.update(self.task, advance=1, rate=f"{self.done_paths / max(el, 1e-9) / 1e6:.2f} Mpaths/s")

    def close(self) -> None:
        if self.p is not None:
            self.p.stop()
            self.p = None
