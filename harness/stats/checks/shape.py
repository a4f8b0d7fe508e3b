"""Whether batch values look normal enough for a t test: skewness and excess kurtosis against
their simulated null distribution."""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ._base import NORMALITY_ALPHA

__all__ = ["normality"]

def _shape_stats(x):
    """Bias-adjusted sample skewness G1 and excess kurtosis G2 along the last axis, and their
    standard errors under normality for n values (the standard small-sample formulas)."""
    n = x.shape[-1]
    d = x - x.mean(-1, keepdims=True)
    d2 = d * d                           # (products, not d**3 and d**4: NumPy's pow is 5x slower here)
    m2 = np.mean(d2, -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        g1 = np.mean(d2 * d, -1) / m2**1.5
        g2 = np.mean(d2 * d2, -1) / m2**2 - 3.0
    G1 = g1 * math.sqrt(n * (n - 1)) / (n - 2)
    G2 = ((n + 1) * g2 + 6.0) * (n - 1) / ((n - 2) * (n - 3))
    ses = math.sqrt(6.0 * n * (n - 1) / ((n - 2) * (n + 1) * (n + 3)))
    sek = 2.0 * ses * math.sqrt((n * n - 1.0) / ((n - 3) * (n + 5)))
    return G1, G2, ses, sek


NULL_DRAWS = 200_000
"""The null sample's size where a p-value is read near the test's threshold (resolution 5e-6)."""
FIRST_DRAWS = 20_000
"""The null sample is drawn in chunks of this many; a p-value far above the threshold is read from
its first chunk (the same draws): a statistic that 200 of them reach has p > 1e-3
(NORMALITY_ALPHA) in the whole sample too, so no decision at that level differs, and a batch
count whose p-values are all far from it costs a tenth (the whole sample took 0.2-0.9 s per batch
count: a fifth of a Mitsuba validate, two fifths of a small suite)."""


@lru_cache(maxsize=64)
def _normality_null(n: int, draws: int = NULL_DRAWS) -> np.ndarray:
    """Sorted null sample of the normality statistic max(|G1| / SES, G2 / SEK) for n normal values,
    by simulation (seeded by n: reproducible; ``draws`` a multiple of FIRST_DRAWS: the first
    ``draws`` of one stream). The z approximations of G1 and G2 are far off in the tail at n = 8..64
    (measured: ~10x too many rejections of normal data at a nominal 1e-3), so the p-value is read
    from this sample instead."""
    rng = np.random.default_rng([20261215, n])
    out = []
    for k in range(0, draws, FIRST_DRAWS):
        G1, G2, ses, sek = _shape_stats(rng.standard_normal((FIRST_DRAWS, n)))
        out.append(np.maximum(np.abs(G1) / ses, G2 / sek))
    return np.sort(np.concatenate(out))


def _exceed(null, stat) -> int:
    return int(null.size - np.searchsorted(null, stat, side="left"))


def _null_p(n: int, stat: float, alpha: float = NORMALITY_ALPHA) -> float:
    """(1 + the null draws at or above ``stat``) / (draws + 1): from the first FIRST_DRAWS where
    at least alpha x NULL_DRAWS of them reach it (then the whole sample's p exceeds ``alpha``
    too: its draws include these), else from all NULL_DRAWS."""
    first = _exceed(_normality_null(n, FIRST_DRAWS), stat)
    if first >= math.ceil(alpha * NULL_DRAWS):
        return (1.0 + first) / (FIRST_DRAWS + 1.0)
    return (1.0 + _exceed(_normality_null(n), stat)) / (NULL_DRAWS + 1.0)


def normality(x) -> dict:
    """Whether B batch values look normal enough for a t test. The statistic is the larger of the
    standardised skewness |G1| / SES (both signs) and excess kurtosis G2 / SEK (heavy tails only:
    light tails do not make a t test anti-conservative); its p-value comes from the statistic's
    null distribution for n normal values, simulated (:func:`_normality_null`; resolution 5e-6
    below 0.01, 5e-5 above, :func:`_null_p`).
    ``batches``: how many batches would make the t test's error terms small, |skewness| / sqrt(B)
    <= 0.1 and excess kurtosis / B <= 0.1 (Edgeworth: they shrink as 1/sqrt(B) and 1/B).
    Fewer than 8 values, or no spread: not tested."""
    x = np.asarray(x, float).ravel()
    n = len(x)
    if n < 8 or not np.all(np.isfinite(x)):
        return {"tested": False, "p": 1.0}
    top = float(np.max(np.abs(x)))
    if top > 1e60 or 0.0 < top < 1e-60:
        x = x / top                  # (the shape is scale-free; beyond ~1e77 the fourth powers overflow)
    if float(np.var(x)) <= 0:
        return {"tested": False, "p": 1.0}
    G1, G2, ses, sek = (float(v) for v in _shape_stats(x))
    stat = max(abs(G1) / ses, G2 / sek)
    p = _null_p(n, stat)
    need = max(n, int(math.ceil(100.0 * G1 * G1)), int(math.ceil(10.0 * max(G2, 0.0))))
    return {"tested": True, "skewness": G1, "skewness_se": ses, "kurtosis": G2, "kurtosis_se": sek,
            "p": float(p), "batches": need}
