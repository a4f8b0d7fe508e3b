"""The project's own NumPy tracer behind the renderer protocol."""
from __future__ import annotations

import time

import numpy as np

from estimators import EstimatorConfig, get_variant
from estimators.render import render_sums
from ..batch import Batch

__all__ = ["ReferenceRenderer"]


class ReferenceRenderer:
    """``render(scene, spp, seed) -> Batch`` with a named variant or a config."""

    def __init__(self, variant: str | EstimatorConfig = "mis-power", **overrides):
        self.config = get_variant(variant) if isinstance(variant, str) else variant
        if overrides:
            self.config = self.config.replace(**overrides)
        self.name = f"reference:{variant}" if isinstance(variant, str) else "reference:custom"

    def render(self, scene, spp: int, seed: int) -> Batch:
        if isinstance(spp, bool) or not isinstance(spp, (int, np.integer)) or spp < 1:
            raise ValueError(f"spp must be an integer >= 1, got {spp!r}")
        t0 = time.perf_counter()
        s1, s2, s3, audit, truncated, kernel = render_sums(scene, self.config, int(spp), int(seed))
        return Batch(mean=s1 / spp, spp=int(spp), seed=int(seed), seconds=time.perf_counter() - t0,
                     second_moment=s2 / spp, third_moment=s3 / spp, nonfinite=audit.nonfinite,
                     meta={"renderer": self.name, "truncated_paths": truncated, "kernel": kernel,
                           "samples": audit.as_dict()})
