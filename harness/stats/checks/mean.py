"""The image-mean test (one t test across batches of the masked image total's relative error,
Johnson's skewness-corrected from 24 batches on), the boundary hint, and the floor of what
unseen events can explain."""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .. import distributions as D
from ..power import detectable_bias
from ..result import CheckResult
from ._base import JOHNSON_MIN_BATCHES, ROUNDING, _masked, _t_crit, _tol_p
from .shape import normality

__all__ = ["per_batch_relative", "boundary_concentration", "BOUNDARY_REACH", "unseen_event_floor",
           "global_mean_test", "batch_signs", "sign_test_p", "pooled_spread", "POOL_GUARD", "channel_weights"]

def _johnson_p(g, delta: float) -> float:
    """p-value of H0: |mean| <= delta from the values g by Johnson's skewness-corrected t
    (Johnson 1978, "Modified t tests and confidence intervals for asymmetrical populations",
    JASA 73: 536-544): at a boundary mu,

        t1 = [(x - mu) + k3 / (6 s^2 n) + k3 (x - mu)^2 / (3 s^4)] / (s / sqrt(n)),

    k3 the unbiased third central moment, referred to t on n - 1 dof. The two terms remove the
    first-order effect of skewness on the t statistic: with right-skewed batch means a sample
    that lacks the rare large values has both a low mean and a small s, and the plain t test
    rejects it too often (a per-render random factor, lognormal sigma 0.3: measured false
    alarms). For symmetric data k3 ~ 0 and t1 is the plain t. The p-value is the tail of t1 away
    from the null interval, at its nearer boundary (twice that for delta = 0: two-sided).

    Johnson's t1 is a quadratic in d: far from mu its square term wins and turns the statistic
    round (a bias of -6% at t = -52 with right-skewed batch means once read as p = 1, a PASS).
    Hall's cubic term (Hall 1992, "On the removal of skewness by transformation", JRSS B 54:
    221-228), k3^2 d^3 / (27 s^6), makes it monotone in d: with u = d / s and gamma = k3 / s^3 it
    is sqrt(n) [u + gamma / (6n) + gamma u^2 / 3 + gamma^2 u^3 / 27], whose derivative in u is
    sqrt(n) (1 + gamma u / 3)^2 >= 0. Near mu (small u) the cubic term is of a higher order and
    the correction is Johnson's."""
    g = np.asarray(g, float)
    n = len(g)
    return _johnson_p_of(float(g.mean()), float(g.var(ddof=1)), _third_cumulant(g), n, n - 1, delta)


def _third_cumulant(g) -> float:
    """The unbiased third central moment (k3) of the values g (at least 3 of them)."""
    n = len(g)
    return float(np.sum((g - g.mean()) ** 3)) * n / ((n - 1) * (n - 2))


def _johnson_p_of(x: float, s2: float, k3: float, n: int, dof: float, delta: float) -> float:
    """:func:`_johnson_p` from the statistics of n values: their mean ``x``, variance ``s2`` and
    third cumulant ``k3`` (each estimated however the caller can best: :func:`pooled_spread`
    sums them over independent pixels), the statistic referred to t on ``dof``."""
    se = math.sqrt(s2 / n)
    s = math.sqrt(s2)
    gamma = k3 / (s2 * s)

    def t1(mu):
        u = (x - mu) / s
        return math.sqrt(n) * (u + gamma / (6.0 * n) + gamma * u * u / 3.0 + gamma * gamma * u ** 3 / 27.0)
    # the tail away from the null interval [-delta, delta], at its nearer boundary
    up = x >= 0
    t = t1(delta if up else -delta)
    away = float(D.t_sf(t, dof) if up else D.t_cdf(t, dof))
    if delta == 0:
        return float(min(1.0, 2.0 * away))
    # beyond the far boundary (as _tol_p; negligible unless delta is tiny next to se)
    return float(min(1.0, away + D.t_cdf((-abs(x) - delta) / se, dof)))


def per_batch_relative(means, reference, mask):
    """Per batch, the relative error of the masked image total, averaged over
    the channels whose reference total is positive (absolute error where
    every channel's total is zero). Returns (g (B,), per-channel (B, 3), unit)."""
    x = _masked(means, mask).sum(1)           # (B, 3)
    r = reference[mask].sum(0)                # (3,)
    rel = r > 0
    if rel.any():
        per = (x[:, rel] - r[rel]) / r[rel]
        return per.mean(1), per, "relative"
    return (x - r).mean(1), x - r, "absolute"


POOL_GUARD = 0.01
"""The pooled spread (:func:`pooled_spread`) stands in for the image means' own only while it is
at least their spread's 99% lower confidence bound, (B - 1) s^2 / chi2_{0.01, B-1}: where the
image means spread wider than that, pixels are not independent (a filter or a sampler that
correlates them) or a tail too heavy for the pixels' spreads shows, and the test falls back to
the batch means alone (exact for normal batch means whatever the correlation)."""


def channel_weights(reference, mask) -> tuple[np.ndarray, str]:
    """The weights w_c with which :func:`per_batch_relative`'s statistic is sum_p sum_c w_c x_pc
    (minus a constant): 1 / (k r_c) on the k channels whose reference total r_c is positive, else
    1/3 on each (an absolute error)."""
    r = reference[mask].sum(0)
    rel = r > 0
    if rel.any():
        return np.where(rel, 1.0 / (int(rel.sum()) * np.where(rel, r, 1.0)), 0.0), "relative"
    return np.full(3, 1.0 / 3.0), "absolute"


def pooled_spread(means, reference, mask, scale: float = 1.0) -> tuple[float, float, float]:
    """Per batch, the variance, its degrees of freedom and the third cumulant of the image-mean
    statistic, from its pixels, for a renderer whose pixels are independent. The statistic is
    g = sum_p y_p - const with y_p = sum_c w_c x_pc (:func:`channel_weights`), a sum of
    independent terms, so its variance is sum_p Var(y_p) and its third cumulant sum_p k3(y_p):
    each pixel's spread over the B batches adds B - 1 degrees of freedom, so the sum has up to
    P (B - 1), Welch-Satterthwaite's (sum_p s_p^2)^2 (B - 1) / sum_p s_p^4, where the image means'
    own spread has B - 1. (A t test on B - 1 dof pays for its few degrees of freedom in samples:
    at 24 batches and Holm's threshold ~1e-4, ((t_{a/2} + t_{0.99}) / (z_{a/2} + z_{0.99}))^2 =
    1.29.) The pixels' values are divided by ``scale`` (errors near 1e300 must not overflow their
    cubes). (s2, dof, k3); k3 is 0 for fewer than three batches."""
    w, _ = channel_weights(reference, mask)
    y = (_masked(means, mask) / scale) @ w                   # (B, P)
    B = y.shape[0]
    d = y - y.mean(0)
    v = (d * d).sum(0) / (B - 1)
    s2 = float(v.sum())
    v2 = float((v * v).sum())
    dof = _floor_digits(s2 * s2 * (B - 1) / v2) if v2 > 0 else math.inf
    k3 = float((d * d * d).sum()) * B / ((B - 1) * (B - 2)) if B > 2 else 0.0
    return s2, dof, k3


def _floor_digits(x: float, digits: int = 3) -> float:
    """x rounded down to ``digits`` significant digits (at least 1): fewer degrees of freedom, never
    more, and few distinct values for the t quantiles' caches."""
    if not (math.isfinite(x) and x > 1):
        return max(1.0, x) if math.isfinite(x) else x
    q = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return max(1.0, math.floor(x / q) * q)


@lru_cache(maxsize=256)
def _pool_guard(dof: int) -> float:
    """(B - 1) / chi2_{POOL_GUARD, B-1}: the image means' s^2 times this is its 99% lower bound."""
    return dof / float(D.chi2_isf(POOL_GUARD, dof))


BOUNDARY_REACH = 2
"""Pixels within this many pixels (Chebyshev) of a pixel straddling a region boundary are 'near' it."""


def boundary_concentration(means, reference, mask, *, reach: int = BOUNDARY_REACH) -> dict | None:
    """Whether a bias lives near region boundaries (what a pixel filter wider than the declared
    box gives) rather than everywhere: the per-batch relative error of the pixels within ``reach``
    of a masked pixel (one straddling a boundary) and of the pixels farther in, each with its t.
    None where either set is empty or there are fewer than three batches. A hint for a failing
    check's message, not a test of its own."""
    B = means.shape[0]
    if B < 3 or mask.all() or not mask.any():
        return None
    out = ~mask
    grown = out.copy()
    H, W = mask.shape
    for di in range(-reach, reach + 1):
        for dj in range(-reach, reach + 1):
            sh = np.zeros_like(out)
            sh[max(di, 0):H + min(di, 0), max(dj, 0):W + min(dj, 0)] = \
                out[max(-di, 0):H + min(-di, 0), max(-dj, 0):W + min(-dj, 0)]
            grown |= sh
    near, far = mask & grown, mask & ~grown
    if not near.any() or not far.any():
        return None
    res = {}
    for name, m in (("near", near), ("far", far)):
        g, _, _ = per_batch_relative(means, reference, m)
        se = float(np.std(g, ddof=1) / math.sqrt(B))
        b = float(np.mean(g))
        res[name] = {"bias": b, "t": b / se if se > 0 else (0.0 if b == 0 else math.copysign(math.inf, b)),
                     "pixels": int(m.sum())}
    t_crit = _t_crit(0.0005, B - 1)        # a two-sided 0.001 test on each set
    res["concentrated"] = bool(abs(res["near"]["t"]) > t_crit and abs(res["far"]["t"]) <= t_crit
                               and abs(res["near"]["bias"]) > 3 * abs(res["far"]["bias"]))
    return res


def unseen_event_floor(samples: float, alpha: float) -> float:
    """The relative excess of a non-negative estimator's mean that events no sample reached can
    explain at level ``alpha``: samples that are zero (or far below the mean) with probability
    p pull the mean down by up to p, and ``samples`` draws miss them all with probability
    (1 - p)^samples >= alpha while p <= ln(1 / alpha) / samples. An excess below that is not
    evidence of bias: a near-delta lobe sampled by its visible normals has weight 0 (wi below
    the horizon) with probability ~alpha^2, and a run that never drew one sits above the
    answer by that much with zero spread."""
    return math.log(1.0 / alpha) / samples if samples > 0 else math.inf


def global_mean_test(means, reference, mask, alpha: float, *, tolerance: float = 0.0,
                     name: str = "image-mean", independent_pixels: bool = False,
                     spread_batches: int | None = None, _dark_ok: bool = True) -> CheckResult:
    """One-sample t test on the masked image total across batches.

    The statistic per batch is the relative error of the image total averaged
    over channels: one number per independent batch, so the t test on B - 1
    dof is exact for normal batch means whatever the correlation between pixels
    (and between channels). From JOHNSON_MIN_BATCHES batches on, the p-value is
    Johnson's skewness-corrected one (:func:`_johnson_p`), nearer its level for
    skewed batch means (a renderer whose whole image carries one random factor
    per render: 1.10% against 1.41% for the plain t at alpha 1%, 32 batches). It has the most power for a systematic bias; per-channel and
    per-pixel deviations are the pixel tests' job. With ``tolerance`` delta > 0
    it tests H0: |bias| <= delta at the boundary.

    With ``independent_pixels`` (the renderer guarantees them) the standard error is the pixels'
    (:func:`pooled_spread`): the same statistic, its variance estimated with P (B - 1) degrees of
    freedom instead of B - 1, and Johnson's correction from the pixels' third cumulants at any
    batch count, so that the test's t quantiles are nearly the z test's and its samples near
    the information limit. Where the image means spread wider than the pixels allow (their
    spread's 99% lower bound above the pooled one, POOL_GUARD) it falls back to the image means
    alone, and says so.

    ``spread_batches`` B0 < B (Stein's two-stage test, Stein 1945, "A two-sample test for a linear
    hypothesis whose power is independent of the variance", Ann. Math. Stat. 16: 243-258): where
    the test reads the image means alone, their spread is taken from the first B0 batches only,
    on B0 - 1 dof, and the mean from all B. The suite passes it where batches were added after
    the first B0 for precision, sized from the spread alone: for normal batch means the mean of
    all B is then independent of the first B0's spread and of B, so t = mean / (s_B0 / sqrt(B))
    is t on B0 - 1 dof exactly, where the spread of all B, which decided when to stop adding,
    makes the test liberal (1.13x nominal at 1e-3 and 1e-4, docs/calibration.md). Johnson's
    correction then takes that spread and the skewness (k3 / s^3) of all B batches."""
    B = means.shape[0]
    if B < 2:
        raise ValueError(f"global_mean_test needs at least 2 batches, got {B}")
    if not np.any(mask):
        return CheckResult.skip(name, "no pixel where the reference is exact", alpha)
    with np.errstate(all="ignore"):
        g, per, unit = per_batch_relative(means, reference, mask)
    if not np.all(np.isfinite(g)) or not np.all(np.isfinite(reference[mask])):
        return CheckResult.skip(name, "non-finite batch means (NaN or Inf in the images, or an image total beyond "
                                      "float64): the finite check judges the renderer", alpha)
    s0 = float(np.max(np.abs(g)))                  # scaled: errors near 1e300 must not overflow their square
    b = float(s0 * np.mean(g / s0)) if s0 > 0 else 0.0
    se = float(s0 * np.std(g / s0, ddof=1) / math.sqrt(B)) if s0 > 0 else 0.0
    # spread at rounding level is no spread: relative errors of exact estimators are ~1e-16
    scale = 1.0 if unit == "relative" else max(1.0, float(np.abs(_masked(means, mask)).sum(1).mean()))
    black = False
    dof: float = B - 1
    pooled = stein = None
    if se <= ROUNDING * scale:
        exact = abs(b) <= ROUNDING * scale
        p = 1.0 if (exact or abs(b) <= tolerance) else 0.0
        t = 0.0
        extra_msg = "" if exact else f"; zero spread across batches but off by {b:.3g}"
        # every sample zero where the answer is positive: a renderer that renders black, or one whose
        # contributions are rarer than the samples drawn (BSDF sampling of a tiny light). A
        # non-negative estimator can be all zero with any probability, so the data cannot tell
        black = not exact and bool(np.all(_masked(means, mask) == 0)) and bool(np.any(_masked(reference[None], mask) > 0))
        if black:
            extra_msg = ("; every batch is zero where the answer is positive: the renderer renders black, or no "
                         "sample reached a contribution (rarer than the samples drawn)")
    else:
        pooled = None
        if independent_pixels and B > 2:
            with np.errstate(all="ignore"):
                s2, nu, k3 = pooled_spread(means, reference, mask, s0)
            s2_means = float(np.var(g / s0, ddof=1))
            if math.isfinite(s2) and math.isfinite(k3) and s2 > 0 and \
                    s2 >= s2_means * _pool_guard(B - 1):
                pooled = (s2, nu, k3)
                se = s0 * math.sqrt(s2 / B)
                dof = nu
        if pooled is None and spread_batches is not None and 2 <= spread_batches < B:
            s2_first = float(np.var(g[:spread_batches] / s0, ddof=1))
            if s2_first > 0:
                stein = (s2_first, int(spread_batches))
                se = s0 * math.sqrt(s2_first / B)
                dof = spread_batches - 1
        t = b / se
        # (scale-free: computed on g / s0, so that errors near 1e300 do not overflow their powers)
        if pooled is not None:
            p = _johnson_p_of(b / s0, pooled[0], pooled[2], B, dof, tolerance / s0)
            extra_msg = f" (pooled over {int(np.count_nonzero(mask))} independent pixels)"
        elif stein is not None:
            if B >= JOHNSON_MIN_BATCHES:
                # (the skewness k3 / s^3 of all B batches, scaled to the first batches' spread: a
                # spread from few batches that happens to be small must not inflate the correction)
                s2_all = float(np.var(g / s0, ddof=1))
                k3 = _third_cumulant(g / s0) * (stein[0] / s2_all) ** 1.5
                p = _johnson_p_of(b / s0, stein[0], k3, B, dof, tolerance / s0)
            else:
                p = _tol_p(b / s0, se / s0, dof, tolerance / s0)
            extra_msg = (f"; the spread from the first {stein[1]} of the {B} batches (Stein's two-stage test: "
                         "the batches after them were added for precision)")
        else:
            p = (_johnson_p(g / s0, tolerance / s0) if B >= JOHNSON_MIN_BATCHES
                 else _tol_p(b / s0, se / s0, B - 1, tolerance / s0))
            extra_msg = ""
        if pooled is None and independent_pixels and B > 2:
            extra_msg += ("; the image means spread wider than their pixels allow (pixels correlated, or a heavy "
                          "tail): tested on the image means alone")
    tcrit = _t_crit(alpha / 2, dof)
    ci = (b - tcrit * se, b + tcrit * se)
    det = detectable_bias(se, dof, alpha) + tolerance
    # pixels whose every batch mean was zero (to rounding) where the answer is positive: for a non-negative estimator
    # the data cannot tell a black region from contributions rarer than the samples drawn (as for
    # an all-zero image); the rest of the image, tested alone, says whether anything else is off
    dark = None
    if not black and b < 0 and _dark_ok:
        # (zero to rounding: a lobe cos^1e5 evaluated away from its peak leaves 1e-40, not 0)
        with np.errstate(invalid="ignore", over="ignore"):
            tiny = np.abs(means) <= ROUNDING * np.abs(reference)[None]
        zero = mask & np.all(tiny, axis=(0, 3)) & np.any(reference > 0, axis=-1)
        if zero.any() and (mask & ~zero).any():
            rest = global_mean_test(means, reference, mask & ~zero, alpha, tolerance=tolerance, name=name,
                                    independent_pixels=independent_pixels, spread_batches=spread_batches,
                                    _dark_ok=False)
            dark = {"pixels": int(zero.sum()), "of": int(np.count_nonzero(mask)), "p_rest": float(rest.p_value),
                    "bias_rest": rest.bias}
    msg = (f"bias {b:+.3g} ({unit}), CI [{ci[0]:+.3g}, {ci[1]:+.3g}], t = {t:.3g} on {dof:.4g} dof"
           + (f", tolerance {tolerance:g}" if tolerance else "") + extra_msg)
    return CheckResult(name, t, p, alpha, p > alpha, msg, dof=dof, detectable_bias=det, bias=b, ci=ci,
                       bias_unit=unit, tolerance=tolerance, se=se, assumes_independent_pixels=pooled is not None,
                       extra={"channel_bias": per.mean(0).tolist(), "normality": normality(g / s0 if s0 > 0 else g),
                              "all_zero": black, "pixels": int(np.count_nonzero(mask)), "dark": dark,
                              "signs": batch_signs(g, tolerance),
                              **({"spread_batches": stein[1]} if stein is not None else {})})


def batch_signs(g, tolerance: float = 0.0) -> dict:
    """Where the per-batch errors lie against the null interval [-tolerance, tolerance]: how many
    below and above it, how far the nearest batch is beyond each end (positive where every batch is
    beyond it), and the batches' own range. What a verdict reads when the batch means' shape puts
    the t test in doubt (:func:`sign_test_p`)."""
    g = np.asarray(g, float)
    return {"batches": int(g.size), "below": int(np.sum(g < -tolerance)), "above": int(np.sum(g > tolerance)),
            "gap_below": float(-tolerance - g.max()), "gap_above": float(g.min() - tolerance),
            "range": float(g.max() - g.min())}


def sign_test_p(k: int, n: int) -> float:
    """Two-sided p-value of k of n on one side under a fair coin: 2 P(X >= k), X ~ Bin(n, 1/2),
    exact (it assumes nothing about the shape of what was counted)."""
    k = max(k, n - k)
    tail = sum(math.comb(n, i) for i in range(k, n + 1)) / 2.0 ** n
    return float(min(1.0, 2.0 * tail))
