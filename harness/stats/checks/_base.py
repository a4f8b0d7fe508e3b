"""What the checks share: the rounding slack of "exact", the shape guards' thresholds, normal
scores of t values, the tolerance test's p-value, cached t quantiles."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .. import distributions as D

__all__ = ["ROUNDING", "MAX_REL_SPREAD", "MAX_MEAN_SKEW", "NORMALITY_ALPHA", "JOHNSON_MIN_BATCHES",
           "FORMAT_FLOOR_ROUNDOFFS"]

ROUNDING = 64 * np.finfo(np.float64).eps  # "exact to rounding": relative slack for float64 sums
MAX_REL_SPREAD = 0.3  # pixel tests need batch means whose sd is at most this fraction of their value
MAX_MEAN_SKEW = 0.1   # ... and a tested mean whose skewness gamma / sqrt(B spp) is at most this
NORMALITY_ALPHA = 1e-3  # batch means significantly skewed or heavy-tailed at this level: a t test is not calibrated
FORMAT_FLOOR_ROUNDOFFS = 4  # a bias within this many unit roundoffs of the images' format is not evidence (float32:
                            # 4 x 2^-24 = 2.4e-7 relative: one rounding of the value, one of its sum, each up to 1 ulp)
JOHNSON_MIN_BATCHES = 24  # from here on the image-mean p-value is Johnson's skewness-corrected one (below, its own
                          # noise inflates the rate on normal data: 1.27% at alpha 1% with 12 batches, measured)


def _masked(x, mask):
    """(B, H, W, 3) -> (B, K, 3) over the masked pixels."""
    return x[:, mask, :]


def _t_to_z(t, dof):
    """Signed normal score with the same two-sided p-value as t on dof."""
    t = np.asarray(t, float)
    p_half = np.asarray(D.t_sf(np.abs(t), dof), float)
    z = np.where(p_half > 0, -np.asarray(D.norm_ppf(np.clip(p_half, 1e-320, 0.5)), float), np.inf)
    return np.sign(t) * z, 2 * p_half


def _tol_p(b, se, dof, delta):
    """p-value of H0: |bias| <= delta, at the boundary |bias| = delta
    (for delta = 0 this is the two-sided t test)."""
    b = abs(b)
    return float(min(1.0, D.t_sf((b - delta) / se, dof) + D.t_cdf((-b - delta) / se, dof)))


@lru_cache(maxsize=4096)
def _t_crit_cached(q: float, dof: float) -> float:
    return D.t_isf(q, dof)


def _t_crit(q: float, dof: float) -> float:
    return _t_crit_cached(float(q), round(float(dof), 6))


def _exact(a, b):
    return np.abs(a - b) <= ROUNDING * np.maximum(np.abs(a), np.abs(b)) + 1e-300


def _welch(a, b):
    na, nb = len(a), len(b)
    va, vb = a.var(0, ddof=1) / na, b.var(0, ddof=1) / nb
    se = np.sqrt(va + vb)
    with np.errstate(divide="ignore", invalid="ignore"):
        dof = (va + vb) ** 2 / (va**2 / (na - 1) + vb**2 / (nb - 1))
    return a.mean(0) - b.mean(0), se, dof
