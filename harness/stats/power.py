"""Power: the smallest bias a test detects, and sample-size planning."""
from __future__ import annotations

import math

from functools import lru_cache

from .distributions import bf_isf, norm_isf, t_isf as _t_isf


@lru_cache(maxsize=4096)
def t_isf(q: float, dof: float) -> float:
    return _t_isf(q, dof)

__all__ = ["detectable_bias", "plan_samples", "bf_quantile", "bf_quantiles"]


def bf_quantile(q: float, bf: dict) -> float:
    """The Behrens-Fisher distribution's upper-``q`` quantile for a check's
    ``extra["behrens_fisher"]`` (its dof and weights; the quantile scales with the check's se)."""
    (fa, fb), (ua, ub) = bf["dof"], bf["weights"]
    return _bf_isf(float(q), float(fa), float(fb), round(float(ua), 12), round(float(ub), 12))


def bf_quantiles(a: float, b: float, bf: dict) -> float:
    """bf_quantile(a) + bf_quantile(b): a detectable bias's two quantiles (level, power)."""
    return bf_quantile(a, bf) + bf_quantile(b, bf)


@lru_cache(maxsize=4096)
def _bf_isf(q: float, fa: float, fb: float, ua: float, ub: float) -> float:
    return bf_isf(q, fa, fb, ua, ub)


def detectable_bias(se: float, dof: float | None, alpha: float, power: float = 0.99, two_sided: bool = True,
                    bf: dict | None = None) -> float:
    """Smallest true bias detected with probability ``power`` by a t (or z, if
    dof is None) test with standard error ``se`` at level ``alpha``:
    (t_{1-alpha/2} + t_{power}) * se (shifted-t approximation). ``bf``: a
    Behrens-Fisher test's dof and weights (a check's ``extra["behrens_fisher"]``,
    :func:`checks.welch_global`): that distribution's quantiles instead of t's."""
    a = alpha / 2 if two_sided else alpha
    if bf is not None:
        return bf_quantiles(a, 1 - power, bf) * se
    if dof is None or not math.isfinite(dof):
        return (norm_isf(a) + norm_isf(1 - power)) * se
    return (t_isf(float(a), round(float(dof), 6)) + t_isf(float(1 - power), round(float(dof), 6))) * se


def plan_samples(pilot_var_per_sample: float, target_bias: float, alpha: float, *, power: float = 0.99,
                 batches: int = 32, min_spp: int = 1) -> tuple[int, int]:
    """(batches, spp) so that the batch-means t test with ``batches`` batches
    detects ``target_bias`` with ``power`` at ``alpha``, given the per-sample
    variance of the tested statistic from a pilot run (same units as target).

    se = sqrt(var / (B spp)) must be <= target / (t_{1-a/2,B-1} + t_{power,B-1}).
    """
    if target_bias <= 0 or not math.isfinite(target_bias):
        raise ValueError(f"target_bias must be > 0, got {target_bias!r}")
    if batches < 2:
        raise ValueError(f"batches must be >= 2, got {batches!r}")
    if pilot_var_per_sample <= 0:
        return batches, min_spp
    k = t_isf(alpha / 2, batches - 1) + t_isf(1 - power, batches - 1)
    n_total = pilot_var_per_sample * (k / target_bias) ** 2
    return batches, max(min_spp, int(math.ceil(n_total / batches)))
