"""One precision policy for both tracers: the dtype, the self-intersection
epsilon and the shadow-ray shrink factor.

A ray leaving a surface starts *at* the surface point (an offset origin would
make the light pdf of a BSDF hit differ from the one light sampling used, and
the MIS weights would no longer sum to one); the self-hit is skipped by
accepting only hits with ``t > eps``. ``eps`` follows the scene's size (its
radius), and where the scene lies far from the origin, the rounding of its
coordinates (a multiple of the dtype's epsilon times their magnitude): a
scene of radius 5 at 1e7 from the origin gets 2.3e-6 in float64, not the
1 that a multiple of the magnitude alone gave (which skipped every BSDF-sampled
hit on a light nearer than 1: -11% on ``stress:translated@1e7``).
A shadow ray stops ``shrink`` short of the light point, so the light's own
surface does not block it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Precision", "precision"]

_EPS = {"float64": 1e-7, "float32": 5e-4}        # ray epsilon per unit of scene radius
_ULPS = 1024                                      # ... and at least this many ulps of the largest coordinate
_SHRINK = {"float64": 1e-6, "float32": 1e-3}     # relative shortening of shadow rays


@dataclass(frozen=True)
class Precision:
    """``dt`` the NumPy dtype of path state; ``eps`` the smallest accepted hit
    distance of a ray from a surface point; ``shrink`` the factor applied to a
    shadow ray's length."""

    dt: type
    eps: float
    shrink: float


def precision(dtype: str, radius: float, magnitude: float) -> Precision:
    """The policy for ``dtype`` ('float64' or 'float32') in a scene of ``radius`` (half its
    bounding box's diagonal) whose coordinates reach ``magnitude``."""
    dt = np.float32 if dtype == "float32" else np.float64
    eps = max(_EPS[dtype] * radius, _ULPS * float(np.finfo(dt).eps) * magnitude)
    return Precision(dt, eps, 1.0 - _SHRINK[dtype])
