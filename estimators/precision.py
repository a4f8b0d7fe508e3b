"""One precision policy for both tracers: the dtype, the self-intersection
epsilon and the shadow-ray shrink factor.

A ray leaving a surface starts *at* the surface point (an offset origin would
make the light pdf of a BSDF hit differ from the one light sampling used, and
the MIS weights would no longer sum to one); the self-hit is skipped by
accepting only hits with ``t > eps``, ``eps`` relative to the scene's extent.
A shadow ray stops ``shrink`` short of the light point, so the light's own
surface does not block it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Precision", "precision"]

_EPS = {"float64": 1e-7, "float32": 5e-4}        # ray epsilon per unit of scene scale
_SHRINK = {"float64": 1e-6, "float32": 1e-3}     # relative shortening of shadow rays


@dataclass(frozen=True)
class Precision:
    """``dt`` the NumPy dtype of path state; ``eps`` the smallest accepted hit
    distance of a ray from a surface point; ``shrink`` the factor applied to a
    shadow ray's length."""

    dt: type
    eps: float
    shrink: float


def precision(dtype: str, scale: float) -> Precision:
    """The policy for ``dtype`` ('float64' or 'float32') in a scene whose
    coordinates reach ``scale`` (>= 1)."""
    return Precision(np.float32 if dtype == "float32" else np.float64, _EPS[dtype] * scale, 1.0 - _SHRINK[dtype])
