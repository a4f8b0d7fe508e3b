"""Sample-size planning: from a pilot's variance to each case's spp, and the
convergence levels a rate check renders beside the main batches."""
from __future__ import annotations

import math

import numpy as np

from ..stats import checks, power

__all__ = ["per_sample_var_of_g", "plan_spp", "LEVELS", "level_purpose", "level_spp"]

LEVELS = (1, 2)
"""Convergence levels: level k renders the main batches' spp / 4^k."""


def level_purpose(k: int) -> str:
    """The batches' purpose for convergence level k (part of their seeds' key)."""
    return f"level{k}"


def level_spp(spp: int, k: int) -> int:
    return max(1, spp // 4**k)


def per_sample_var_of_g(pilot, ref):
    """Per-sample variance of the image-mean statistic, from the pilot's
    per-sample variances when available (pixels independent), else from the
    spread of the pilot batch means."""
    mask = ref.mask
    r = ref.value[mask].sum(0)
    rel = r > 0
    if pilot.variances is not None:
        v = pilot.variances[:, mask, :].mean(0).sum(0)        # (3,)
        if rel.any():
            return float(np.sum(v[rel] / r[rel] ** 2) / rel.sum() ** 2)
        return float(np.sum(v) / 9)
    g, _, _ = checks.per_batch_relative(pilot.means, ref.value, mask)
    return float(np.var(g, ddof=1) * pilot.spp) if len(g) > 1 else math.inf


def plan_spp(case, pilot, ref, prof, alpha_plan: float, target_bias: float) -> int:
    """Samples per pixel per batch for a case: enough for its image-mean test to detect
    ``target_bias`` with 99% power at ``alpha_plan`` (Holm's strictest threshold) with the
    profile's batches; at least 64 for a convergence check; enough per pixel for near-normal
    pixel means where the pilot's samples are skewed; capped by the profile."""
    var_g = per_sample_var_of_g(pilot, ref)
    if not math.isfinite(var_g):
        spp = prof.max_spp
    else:
        _, spp = power.plan_samples(var_g, target_bias, alpha_plan, batches=prof.batches, min_spp=prof.min_spp)
    if "convergence" in case.checks:
        spp = max(spp, 64)
    if "pixels" in case.checks and pilot.skewness:
        # enough samples per pixel for near-normal pixel means, if the profile allows
        need = (pilot.skewness / checks.MAX_MEAN_SKEW) ** 2 / prof.batches
        spp = max(spp, int(math.ceil(need)))
    return min(spp, prof.max_spp)
