"""Console tables (rich)."""
from __future__ import annotations

import sys

from rich.console import Console
from rich.table import Table


def console(stderr: bool = False) -> Console:
    return Console(stderr=stderr, soft_wrap=False, width=None if sys.stdout.isatty() else 160)


def table(title: str, columns, rows, *, styles=None) -> None:
    t = Table(title=title, show_lines=False)
    for c in columns:
        t.add_column(c, overflow="fold")
    for i, r in enumerate(rows):
        t.add_row(*[str(x) for x in r], style=(styles[i] if styles else None))
    console().print(t)
