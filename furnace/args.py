"""Argument types: every value is checked where it is parsed, and a bad one names itself."""
from __future__ import annotations

import argparse
import math


def positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {s!r}")
    return v


def number(name: str, ok, need: str):
    """A float converter for ``name`` that accepts finite values with ``ok(v)``; ``need`` says what
    is accepted ("a number > 0")."""
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be {need}, got {s!r}") from None
        if not (math.isfinite(v) and ok(v)):
            raise argparse.ArgumentTypeError(f"{name} must be {need}, got {s!r}")
        return v
    return conv


def positive_float(name: str):
    return number(name, lambda v: v > 0, "a number > 0")


alpha = number("alpha", lambda v: 0 < v <= 0.5, "a number in (0, 0.5]")
nonneg_float = number("tolerance", lambda v: v >= 0, "a number >= 0")


def int_at_least(name: str, lo: int):
    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {lo}, got {s!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"{name} must be an integer >= {lo}, got {s!r}")
        return v
    return conv


def int_range(name: str, lo: int, hi: int):
    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer in [{lo}, {hi}], got {s!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be an integer in [{lo}, {hi}], got {s!r}")
        return v
    return conv


seed = int_at_least("seed", 0)


def check_outputs(files=(), dirs=()) -> None:
    """Refuse, before a run starts, output paths it could not write at its end: a file whose
    folder does not exist or is not writable, a report folder that is a file or cannot be
    made. ``files`` / ``dirs``: (flag, path or None) pairs."""
    import os
    from pathlib import Path

    from harness.errors import FurnaceError
    for flag, path in files:
        if path in (None, "-"):
            continue
        p = Path(path)
        folder = p.parent if str(p.parent) else Path(".")
        if p.is_dir():
            raise FurnaceError(f"{flag} {path}: is a folder, not a file")
        if not folder.is_dir():
            raise FurnaceError(f"{flag} {path}: folder {folder} does not exist")
        if not os.access(folder, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
            raise FurnaceError(f"{flag} {path}: not writable")
    for flag, path in dirs:
        if path is None:
            continue
        p = Path(path)
        if p.exists() and not p.is_dir():
            raise FurnaceError(f"{flag} {path}: exists and is not a folder")
        probe = p if p.exists() else next((q for q in p.parents if q.exists()), Path("."))
        if not os.access(probe, os.W_OK):
            raise FurnaceError(f"{flag} {path}: {probe} is not writable")
