"""The frozen result every check returns; reports only read it."""
from __future__ import annotations

from dataclasses import dataclass, field, asdict
import math

import numpy as np

__all__ = ["CheckResult"]


@dataclass(frozen=True)
class CheckResult:
    """Outcome of one statistical check.

    ``p_value`` is the check's own; ``passed`` compares it with ``alpha`` (a
    suite may re-decide with Holm, see ``harness.stats.multiple``).
    ``bias`` with ``ci`` (confidence interval at 1 - alpha) is the estimated
    error, ``detectable_bias`` the smallest error the check finds with 99%
    power, both in ``bias_unit`` ("relative" or "absolute").
    ``se`` is the standard error of ``bias`` (so a verdict can recompute the
    detectable bias at a stricter threshold than the check's own).
    ``assumes_independent_pixels`` says whether combining pixels relied on
    independence between pixels. ``maps`` holds per-pixel arrays (z, p) for
    diagnostics; it is left out of JSON.
    """

    name: str
    statistic: float
    p_value: float
    alpha: float
    passed: bool
    message: str
    dof: float | None = None
    detectable_bias: float | None = None
    bias: float | None = None
    ci: tuple | None = None
    bias_unit: str = "relative"
    tolerance: float = 0.0
    se: float | None = None
    assumes_independent_pixels: bool = False
    skipped: bool = False
    maps: dict = field(default_factory=dict, compare=False, repr=False)
    extra: dict = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        """JSON-ready: numbers stay numbers; a NaN or infinite one becomes null (JSON has no NaN),
        and ``nonfinite`` names each such field with what it was ("nan", "inf", "-inf")."""
        d = asdict(self)
        d.pop("maps")
        nonfinite = {}

        def clean(v, path=""):
            if isinstance(v, (float, np.floating)):
                v = float(v)
                if math.isfinite(v):
                    return v
                nonfinite[path] = str(v)
                return None
            if isinstance(v, (np.integer,)):
                return int(v)
            if isinstance(v, (np.bool_,)):
                return bool(v)
            if isinstance(v, (list, tuple)):
                return [clean(x, f"{path}[{i}]") for i, x in enumerate(v)]
            if isinstance(v, dict):
                return {k: clean(x, f"{path}.{k}" if path else k) for k, x in v.items()}
            if isinstance(v, np.ndarray):
                return clean(v.tolist(), path)
            return v
        out = {k: clean(v, k) for k, v in d.items()}
        if nonfinite:
            out["nonfinite"] = nonfinite
        return out

    @staticmethod
    def skip(name: str, reason: str, alpha: float = 0.01) -> "CheckResult":
        return CheckResult(name, math.nan, math.nan, alpha, True, f"skipped: {reason}", skipped=True)
