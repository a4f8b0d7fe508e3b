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


def alpha(s):
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"alpha must be a number in (0, 0.5], got {s!r}") from None
    if not (0 < v <= 0.5):
        raise argparse.ArgumentTypeError(f"alpha must be in (0, 0.5], got {s!r}")
    return v


def positive_float(name):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number > 0, got {s!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"{name} must be a number > 0, got {s!r}")
        return v
    return conv


def nonneg_float(s):
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"tolerance must be a number >= 0, got {s!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"tolerance must be a number >= 0, got {s!r}")
    return v
