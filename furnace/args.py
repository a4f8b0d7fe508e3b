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
