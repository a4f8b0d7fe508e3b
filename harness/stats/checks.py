"""Statistical checks as pure functions returning :class:`CheckResult`.

Inputs are stacks of independent batch means (B, H, W, 3), a reference image
(H, W, 3) and a mask (H, W) of pixels where the reference is exact. Every
decision comes from the data's own variance and a stated alpha; there is no
fixed tolerance on a Monte Carlo estimate and no variance floor: a pixel or
statistic with zero spread is handled explicitly (exact to rounding, or a
failure that says so).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from . import distributions as D
from .multiple import sidak
from .power import detectable_bias
from .result import CheckResult

__all__ = ["normality", "NORMALITY_ALPHA", "pixel_tests",
           "testable_pixels", "pixel_skew_ok", "global_mean_test", "welch_global", "welch_pixels", "variance_test",
           "variance_test_samples", "variance_ordering", "zero_variance", "convergence_rate",
           "nonfinite_check", "seed_check", "ROUNDING",
           "sample_range_check", "pixel_range", "unseen_event_floor"]

ROUNDING = 64 * np.finfo(np.float64).eps  # "exact to rounding": relative slack for float64 sums
MAX_REL_SPREAD = 0.3  # pixel tests need batch means whose sd is at most this fraction of their value
MAX_MEAN_SKEW = 0.1   # ... and a tested mean whose skewness gamma / sqrt(B spp) is at most this
NORMALITY_ALPHA = 1e-3  # batch means significantly skewed or heavy-tailed at this level: a t test is not calibrated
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
    x, s2 = float(g.mean()), float(g.var(ddof=1))
    k3 = float(np.sum((g - x) ** 3)) * n / ((n - 1) * (n - 2))
    se = math.sqrt(s2 / n)

    s = math.sqrt(s2)
    gamma = k3 / (s2 * s)

    def t1(mu):
        u = (x - mu) / s
        return math.sqrt(n) * (u + gamma / (6.0 * n) + gamma * u * u / 3.0 + gamma * gamma * u ** 3 / 27.0)
    # the tail away from the null interval [-delta, delta], at its nearer boundary
    up = x >= 0
    t = t1(delta if up else -delta)
    away = float(D.t_sf(t, n - 1) if up else D.t_cdf(t, n - 1))
    if delta == 0:
        return float(min(1.0, 2.0 * away))
    # beyond the far boundary (as _tol_p; negligible unless delta is tiny next to se)
    return float(min(1.0, away + D.t_cdf((-abs(x) - delta) / se, n - 1)))


@lru_cache(maxsize=4096)
def _t_crit_cached(q: float, dof: float) -> float:
    return D.t_isf(q, dof)


def _t_crit(q: float, dof: float) -> float:
    return _t_crit_cached(float(q), round(float(dof), 6))


def _exact(a, b):
    return np.abs(a - b) <= ROUNDING * np.maximum(np.abs(a), np.abs(b)) + 1e-300


# ----------------------------------------------------------- normality
def _shape_stats(x):
    """Bias-adjusted sample skewness G1 and excess kurtosis G2 along the last axis, and their
    standard errors under normality for n values (the standard small-sample formulas)."""
    n = x.shape[-1]
    d = x - x.mean(-1, keepdims=True)
    m2 = np.mean(d * d, -1)
    with np.errstate(invalid="ignore", divide="ignore"):
        g1 = np.mean(d**3, -1) / m2**1.5
        g2 = np.mean(d**4, -1) / m2**2 - 3.0
    G1 = g1 * math.sqrt(n * (n - 1)) / (n - 2)
    G2 = ((n + 1) * g2 + 6.0) * (n - 1) / ((n - 2) * (n - 3))
    ses = math.sqrt(6.0 * n * (n - 1) / ((n - 2) * (n + 1) * (n + 3)))
    sek = 2.0 * ses * math.sqrt((n * n - 1.0) / ((n - 3) * (n + 5)))
    return G1, G2, ses, sek


@lru_cache(maxsize=64)
def _normality_null(n: int, draws: int = 200_000) -> np.ndarray:
    """Sorted null sample of the normality statistic max(|G1| / SES, G2 / SEK) for n normal values,
    by simulation (seeded by n: reproducible). The z approximations of G1 and G2 are far off in
    the tail at n = 8..64 (measured: ~10x too many rejections of normal data at a nominal 1e-3),
    so the p-value is read from this sample instead."""
    rng = np.random.default_rng([20261215, n])
    out = []
    for k in range(0, draws, 20_000):
        G1, G2, ses, sek = _shape_stats(rng.standard_normal((20_000, n)))
        out.append(np.maximum(np.abs(G1) / ses, G2 / sek))
    return np.sort(np.concatenate(out))


def normality(x) -> dict:
    """Whether B batch values look normal enough for a t test. The statistic is the larger of the
    standardised skewness |G1| / SES (both signs) and excess kurtosis G2 / SEK (heavy tails only:
    light tails do not make a t test anti-conservative); its p-value comes from the statistic's
    null distribution for n normal values, simulated (:func:`_normality_null`; resolution 5e-6).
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
    null = _normality_null(n)
    p = (1.0 + null.size - np.searchsorted(null, stat, side="left")) / (null.size + 1.0)
    need = max(n, int(math.ceil(100.0 * G1 * G1)), int(math.ceil(10.0 * max(G2, 0.0))))
    return {"tested": True, "skewness": G1, "skewness_se": ses, "kurtosis": G2, "kurtosis_se": sek,
            "p": float(p), "batches": need}


# ----------------------------------------------------------- one sample
def testable_pixels(means, reference, mask, variances=None, spp: int | None = None):
    """Pixels whose batch means are near enough to normal for a t test:
    the spread of batch means (channel-averaged) is at most MAX_REL_SPREAD of
    the value. For rare-event estimators the skewness of a batch mean is about
    its relative spread. Decide this on data *independent* of the tested
    batches (a pilot run): choosing pixels by the same data biases the test."""
    x = means[:, mask, :].mean(2)
    r = reference[mask].mean(1)
    if variances is not None and spp:
        # per-sample variance pooled over all held-out samples (channel sum bounds the channel mean's)
        v = variances[:, mask, :].mean(0)
        s = np.sqrt(v.mean(1) / spp)
    else:
        s = x.std(0, ddof=1)
    scale = np.maximum(np.abs(r), np.abs(x.mean(0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ok = (s <= MAX_REL_SPREAD * scale) | (s <= ROUNDING * scale)
    out = np.zeros(mask.shape, bool)
    out[mask] = ok
    return out


def pixel_skew_ok(skewness: float | None, n_samples: int) -> tuple[bool, str]:
    """Whether per-pixel t tests are trustworthy given the pooled per-sample
    skewness (from an independent pilot's third moments) and the number of
    samples behind each tested pixel mean. Edgeworth: the t test's error
    terms grow with gamma / sqrt(n); the first-order term cancels in a
    two-sided test, the second-order one is ~ (gamma^2 / n) per pixel, which
    summed over K pixels must stay small next to the chi-square's sd sqrt(2K)."""
    if skewness is None:
        return True, ""
    g = skewness / math.sqrt(n_samples)
    if g > MAX_MEAN_SKEW:
        need = int(math.ceil((skewness / MAX_MEAN_SKEW) ** 2))
        return False, (f"samples too skewed for per-pixel t tests (skewness {skewness:.3g} per sample, "
                       f"{g:.2f} per pixel mean > {MAX_MEAN_SKEW:g}; needs ~{need} samples per pixel)")
    return True, ""


def pixel_tests(means, reference, mask, alpha: float, *, testable=None, variances=None, spp: int | None = None,
                name: str = "pixels"):
    """Per-pixel Student t of batch means against the reference (B - 1 dof),
    combined two ways: chi-square of the normal scores (power for many small
    deviations) and the largest |z| with Sidak (for a few large ones).

    The three channels of a pixel come from the same paths and are strongly
    correlated, so each pixel is tested once, on its channel average. Both
    combinations assume *pixels* are independent (true for box-filtered
    renderers; say otherwise with ``assumes_independent_pixels``).

    ``testable`` (H, W) marks pixels whose batch means are near-normal; it must
    come from data independent of ``means`` (see :func:`testable_pixels`). If
    omitted, the first quarter of the batches decides it and the rest are tested.
    Returns (chi2 result, max-z result); both SKIP, with the reason, where the batch means are not
    finite (the finite check judges those) or no pixel is exact."""
    if not np.any(mask) or not np.all(np.isfinite(means[:, mask, :])) or not np.all(np.isfinite(reference[mask])):
        why = ("no pixel where the reference is exact" if not np.any(mask) else
               "non-finite batch means (NaN or Inf in the images): the finite check judges the renderer")
        return CheckResult.skip(f"{name}-chi2", why, alpha), CheckResult.skip(f"{name}-max-z", why, alpha)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        return _pixel_tests(means, reference, mask, alpha, testable, variances, spp, name)


def _pixel_tests(means, reference, mask, alpha, testable, variances, spp, name):
    B = means.shape[0]
    if testable is None:
        if B < 8:
            raise ValueError(f"pixel tests without a pilot need at least 8 batches, got {B}")
        k0 = max(2, B // 4)
        testable = testable_pixels(means[:k0], reference, mask,
                                   None if variances is None else variances[:k0], spp)
        means = means[k0:]
        B = means.shape[0]
    if B < 2:
        raise ValueError(f"pixel tests need at least 2 batches, got {B}")
    sel = mask & testable
    x = means[:, mask, :].mean(2)                   # (B, K) channel averages
    r = reference[mask].mean(1)
    test_k = sel[mask]
    mean = x.mean(0)
    s = x.std(0, ddof=1)
    se = s / math.sqrt(B)
    # A spread at rounding level (identical batch means summed in float) is no
    # spread. Equal to the reference: exact, passes. Different: *untestable*,
    # not "broken": a discrete estimator can repeat itself across batches (all
    # paths of a pixel stopped by RR at the same vertex). Exactness is theory's
    # call (zero_variance); a renderer that repeats its whole image is caught by
    # the image-mean test and the seed check.
    zero = s <= ROUNDING * np.abs(mean)
    exact = zero & _exact(mean, r)
    stuck = zero & ~exact
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(zero, 0.0, (mean - r) / np.where(zero, 1.0, se))
    z, p = _t_to_z(t, B - 1)
    p = np.where(zero, 1.0, p)
    untested = (~zero & ~test_k) | stuck
    p = np.where(untested, 1.0, p)
    zmap = np.full(mask.shape, np.nan)
    zmap[mask] = np.where(untested, np.nan, np.where(exact, 0.0, z))
    random_px = ~zero & test_k
    k = int(random_px.sum())
    chi = float(np.sum(z[random_px] ** 2)) if k else 0.0
    # (a z beyond 1e154 squares to inf: that is a rejection, not a NaN)
    p_chi = (0.0 if math.isinf(chi) else float(D.chi2_sf(chi, k))) if k else 1.0
    where = ""
    ns = int(stuck.sum())
    if ns:
        i = int(np.argmax(stuck))
        pix = tuple(int(v) for v in np.argwhere(mask)[i])
        where = (f"; {ns} pixels untested: identical in every batch yet not the reference "
                 f"(first: pixel {pix}, {mean[i]:.10g} vs {r[i]:.10g})")
    nu = int(untested.sum()) - ns
    if nu:
        where += f"; {nu} pixels untested (batch means too skewed: spread > {MAX_REL_SPREAD:g} of value)"
    res_chi = CheckResult(
        f"{name}-chi2", chi, p_chi, alpha, p_chi > alpha,
        f"sum of z^2 over {k} pixels = {chi:.4g} (expected {k}){where}",
        dof=k, assumes_independent_pixels=True, maps={"z": zmap},
        extra={"exact_pixels": int(exact.sum()), "untested": nu + ns, "stuck": ns})
    m_tests = max(k, 1)
    p_min = float(np.min(p)) if p.size else 1.0
    p_max = sidak(p_min, m_tests)
    zt = np.abs(z[random_px])
    zmax = float(np.max(zt)) if zt.size else 0.0
    res_max = CheckResult(
        f"{name}-max-z", zmax, p_max, alpha, p_max > alpha,
        f"largest |z| = {zmax:.3g} over {m_tests} pixels (Sidak){where}",
        dof=B - 1, assumes_independent_pixels=True, maps={"z": zmap})
    return res_chi, res_max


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
                     name: str = "image-mean", _dark_ok: bool = True) -> CheckResult:
    """One-sample t test on the masked image total across batches.

    The statistic per batch is the relative error of the image total averaged
    over channels: one number per independent batch, so the t test on B - 1
    dof is exact for normal batch means whatever the correlation between pixels
    (and between channels). From JOHNSON_MIN_BATCHES batches on, the p-value is
    Johnson's skewness-corrected one (:func:`_johnson_p`), nearer its level for
    skewed batch means (a renderer whose whole image carries one random factor
    per render: 1.10% against 1.41% for the plain t at alpha 1%, 32 batches). It has the most power for a systematic bias; per-channel and
    per-pixel deviations are the pixel tests' job. With ``tolerance`` delta > 0
    it tests H0: |bias| <= delta at the boundary."""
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
        t = b / se
        # (scale-free: computed on g / s0, so that errors near 1e300 do not overflow their powers)
        p = (_johnson_p(g / s0, tolerance / s0) if B >= JOHNSON_MIN_BATCHES
             else _tol_p(b / s0, se / s0, B - 1, tolerance / s0))
        extra_msg = ""
    tcrit = _t_crit(alpha / 2, B - 1)
    ci = (b - tcrit * se, b + tcrit * se)
    det = detectable_bias(se, B - 1, alpha) + tolerance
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
                                    _dark_ok=False)
            dark = {"pixels": int(zero.sum()), "of": int(np.count_nonzero(mask)), "p_rest": float(rest.p_value),
                    "bias_rest": rest.bias}
    msg = (f"bias {b:+.3g} ({unit}), CI [{ci[0]:+.3g}, {ci[1]:+.3g}], t = {t:.3g} on {B - 1} dof"
           + (f", tolerance {tolerance:g}" if tolerance else "") + extra_msg)
    return CheckResult(name, t, p, alpha, p > alpha, msg, dof=B - 1, detectable_bias=det, bias=b, ci=ci,
                       bias_unit=unit, tolerance=tolerance, se=se, assumes_independent_pixels=False,
                       extra={"channel_bias": per.mean(0).tolist(), "normality": normality(g / s0 if s0 > 0 else g),
                              "all_zero": black, "pixels": int(np.count_nonzero(mask)), "dark": dark})


# ----------------------------------------------------------- two sample
def _welch(a, b):
    na, nb = len(a), len(b)
    va, vb = a.var(0, ddof=1) / na, b.var(0, ddof=1) / nb
    se = np.sqrt(va + vb)
    with np.errstate(divide="ignore", invalid="ignore"):
        dof = (va + vb) ** 2 / (va**2 / (na - 1) + vb**2 / (nb - 1))
    return a.mean(0) - b.mean(0), se, dof


def welch_global(means_a, means_b, mask, alpha: float, *, tolerance: float = 0.0,
                 name: str = "welch-image-mean") -> CheckResult:
    """Welch two-sample test of the per-batch masked image totals (averaged
    over channels, relative to b's mean) of two renderers. Exact under any
    pixel correlation; Welch-Satterthwaite dof."""
    if not np.any(mask):
        return CheckResult.skip(name, "no pixel where the reference is exact", alpha)
    with np.errstate(all="ignore"):
        xa = _masked(means_a, mask).sum(1)
        xb = _masked(means_b, mask).sum(1)
        mb = xb.mean(0)
        pos = np.abs(mb) > 0
        if pos.any():
            ga, gb = (xa[:, pos] / np.abs(mb[pos])).mean(1), (xb[:, pos] / np.abs(mb[pos])).mean(1)
        else:
            ga, gb = xa.mean(1), xb.mean(1)
    if not (np.all(np.isfinite(ga)) and np.all(np.isfinite(gb))):
        return CheckResult.skip(name, "non-finite batch means (NaN or Inf in the images, or an image total beyond "
                                      "float64): the finite check judges the renderer", alpha)
    s0 = float(max(np.max(np.abs(ga)), np.max(np.abs(gb)))) or 1.0     # (scaled: no overflow in squares)
    diff, se, dof = _welch(ga[:, None] / s0, gb[:, None] / s0)
    diff, se, dof = float(diff[0]) * s0, float(se[0]) * s0, float(dof[0])
    if se == 0:
        p, t = (1.0 if abs(diff) <= tolerance + ROUNDING else 0.0), 0.0
        dof = None
    else:
        t = diff / se
        p = _tol_p(diff, se, dof, tolerance)
    tcrit = _t_crit(alpha / 2, dof) if dof else D.norm_isf(alpha / 2)
    ci = (diff - tcrit * se, diff + tcrit * se)
    det = detectable_bias(se, dof, alpha) + tolerance
    na, nb = normality(ga), normality(gb)
    return CheckResult(name, t, p, alpha, p > alpha,
                       f"difference {diff:+.3g} (relative), CI [{ci[0]:+.3g}, {ci[1]:+.3g}], Welch t = {t:.3g} "
                       f"on {dof if dof is None else round(dof, 1)} dof", dof=dof, detectable_bias=det, bias=diff,
                       ci=ci, tolerance=tolerance, se=se,
                       extra={"normality": na if na["p"] <= nb["p"] else nb})


def welch_pixels(means_a, means_b, mask, alpha: float, *, name: str = "welch-pixels") -> CheckResult:
    """Per-pixel Welch tests on channel averages, combined by the largest |z|
    (Sidak; assumes independent pixels). Pixels identical in every batch of
    both renderers are untestable (see :func:`pixel_tests`)."""
    a, b = means_a[:, mask, :].mean(2), means_b[:, mask, :].mean(2)
    diff, se, dof = _welch(a, b)
    zero = se <= ROUNDING * np.maximum(np.abs(a.mean(0)), np.abs(b.mean(0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(zero, 0.0, diff / np.where(zero, 1.0, se))
    z, p = _t_to_z(t, np.where(np.isfinite(dof) & ~zero, dof, 1e6))
    p = np.where(zero, 1.0, p)
    zmap = np.full(mask.shape, np.nan)
    zmap[mask] = np.where(zero, np.nan, z)
    m = max(int((~zero).sum()), 1)
    pm = sidak(float(p.min()), m) if p.size else 1.0
    zmax = float(np.nanmax(np.abs(zmap))) if np.any(~zero) else 0.0
    return CheckResult(name, zmax, pm, alpha, pm > alpha,
                       f"largest per-pixel Welch |z| = {zmax:.3g} over {m} pixels (Sidak)",
                       assumes_independent_pixels=True, maps={"z": zmap})


# ----------------------------------------------------------- variance
def variance_test(variances, sigma2, mask, alpha: float, *, name: str = "variance") -> CheckResult:
    """Per-sample variance against a closed form. Each batch gives an unbiased
    per-sample variance estimate per pixel; the ratio of their masked total to
    the theoretical total, per batch, is averaged over batches and t-tested
    against 1. The spread across batches carries the fourth moment, so this is
    not a normal-data chi-square / F test, and it is valid under pixel
    correlation."""
    B = variances.shape[0]
    if not np.any(mask):
        return CheckResult.skip(name, "no pixel where the reference is exact", alpha)
    if not (np.all(np.isfinite(_masked(variances, mask))) and np.all(np.isfinite(sigma2[mask]))):
        return CheckResult.skip(name, "non-finite per-sample variances (the finite check judges the renderer)", alpha)
    with np.errstate(over="ignore", invalid="ignore"):
        v = _masked(variances, mask).sum(1)            # (B, 3)
        s2 = sigma2[mask].sum(0)                       # (3,)
    pos = s2 > 0
    if not pos.any():
        raise ValueError("variance_test: theory gives zero variance; use zero_variance")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        g = v[:, pos] / s2[pos] - 1.0
    if not np.all(np.isfinite(g)):
        return CheckResult(name, math.inf, 0.0, alpha, False, "variance / theory beyond float64 (the variance is "
                           "astronomically above theory)", dof=B - 1, bias=math.inf, bias_unit="variance-ratio")
    s0 = float(np.max(np.abs(g))) or 1.0               # (scaled: ratios near 1e300 must not overflow a square)
    b, se = s0 * (g / s0).mean(0), s0 * (g / s0).std(0, ddof=1) / math.sqrt(B)
    ps = [(_tol_p(b[c], se[c], B - 1, 0.0) if se[c] > 0 else (1.0 if abs(b[c]) <= 1e-12 else 0.0))
          for c in range(g.shape[1])]
    p = min(1.0, len(ps) * min(ps))
    w = int(np.argmin(ps))
    tcrit = _t_crit(alpha / 2, B - 1)
    with np.errstate(over="ignore"):                   # (ratios near 1e308: the CI's ends may be infinite)
        ci = (float(b[w] - tcrit * se[w]), float(b[w] + tcrit * se[w]))
    return CheckResult(name, float(b[w] / se[w]) if se[w] > 0 else 0.0, p, alpha, p > alpha,
                       f"variance / theory - 1 = {b[w]:+.3g}, CI [{ci[0]:+.3g}, {ci[1]:+.3g}]",
                       dof=B - 1, bias=float(b[w]), ci=ci, detectable_bias=detectable_bias(float(se.max()), B - 1, alpha),
                       bias_unit="variance-ratio", extra={"ratio": (1 + b).tolist()})


def variance_test_samples(x, sigma2: float, alpha: float, *, name: str = "variance-samples") -> CheckResult:
    """Sample variance of raw samples x against sigma2, with Var(S^2) from the
    sample fourth moment: Var(S^2) ~ (m4 - (n - 3)/(n - 1) S^4) / n."""
    x = np.asarray(x, float).ravel()
    n = len(x)
    if n < 4:
        raise ValueError(f"variance_test_samples needs n >= 4, got {n}")
    s2 = x.var(ddof=1)
    m4 = np.mean((x - x.mean()) ** 4)
    v = (m4 - (n - 3) / (n - 1) * s2 * s2) / n
    if v <= 0:
        ok = abs(s2 - sigma2) <= ROUNDING * max(s2, sigma2, 1e-300)
        return CheckResult(name, 0.0, 1.0 if ok else 0.0, alpha, ok, f"S^2 = {s2:.6g} with no spread; theory {sigma2:.6g}")
    z = (s2 - sigma2) / math.sqrt(v)
    p = 2 * D.norm_sf(abs(z))
    return CheckResult(name, z, p, alpha, p > alpha, f"S^2 = {s2:.6g} vs {sigma2:.6g}, z = {z:.3g}",
                       bias=s2 / sigma2 - 1 if sigma2 > 0 else s2)


def variance_ordering(var_lo, var_hi, mask, alpha: float, *, margin: float = 0.0,
                      name: str = "variance-order") -> CheckResult:
    """One-sided Welch test that the theory-lower estimator's per-sample
    variance does *not* exceed the other's plus ``margin`` (per pixel-channel
    average). Rejects (fails) when var_lo is significantly larger."""
    a = _masked(var_lo, mask).mean(axis=(1, 2))
    b = _masked(var_hi, mask).mean(axis=(1, 2))
    diff, se, dof = _welch(a[:, None], b[:, None])
    diff, se, dof = float(diff[0]) - margin, float(se[0]), float(dof[0])
    if se == 0:
        p = 1.0 if diff <= 0 else 0.0
        t = 0.0
    else:
        t = diff / se
        p = float(D.t_sf(t, dof))
    return CheckResult(name, t, p, alpha, p > alpha,
                       f"mean variance {a.mean():.4g} vs {b.mean():.4g} (+ margin {margin:.3g}); one-sided t = {t:.3g}",
                       dof=dof, bias=diff)


def zero_variance(means, variances, reference, mask, *, rtol: float = 1e-7,
                  name: str = "zero-variance") -> CheckResult:
    """Theory says the estimator is exact: every batch mean must equal the
    reference and every per-sample standard deviation must vanish, both to
    ``rtol`` relative. Rounding accumulates over a long path and is amplified
    where geometry nearly degenerates (two points of a sphere almost
    coinciding: ~1e-8 relative seen), while Monte Carlo noise needs ~1e14
    samples to come within 1e-7; use ~1e-4 for float32 renderers.
    Deterministic (p is 1 or 0)."""
    x = _masked(means, mask)
    r = reference[mask][None]
    scale = np.maximum(np.abs(r), 1e-300)
    with np.errstate(all="ignore"):                 # (inf and NaN deviations are failures, below)
        dev = np.abs(x - r) / scale
    dev = np.where(np.isnan(dev), np.inf, dev)
    worst = float(dev.max()) if dev.size else 0.0
    ok = worst <= rtol
    vmax = 0.0
    if variances is not None:
        with np.errstate(all="ignore"):
            rel = np.sqrt(_masked(variances, mask)) / scale
        rel = np.where(np.isnan(rel), np.inf, rel)
        vmax = float(rel.max()) if rel.size else 0.0
        ok &= vmax <= rtol
    msg = f"largest relative deviation {worst:.3g}, largest relative sample std {vmax:.3g} (tolerance {rtol:g})"
    return CheckResult(name, worst, 1.0 if ok else 0.0, 0.0, bool(ok), msg + ("" if ok else ": should be exact"))


def convergence_rate(levels, reference, mask, alpha: float, *, name: str = "convergence") -> CheckResult:
    """Slope of log RMSE against log N. ``levels`` is a list of (spp, means
    (B, H, W, 3)). Per level, the per-batch relative MSE e_b gives MSE and the
    delta-method variance of log MSE; weighted least squares gives the slope
    and its standard error; z tests slope = -1/2. A bias floor makes the slope
    shallower and is detected."""
    xs, ys, ws = [], [], []
    if not np.any(mask):
        return CheckResult.skip(name, "no pixel where the reference is exact", alpha)
    r = reference[mask]
    with np.errstate(all="ignore"):
        scale = float(np.mean(r**2))
    scale = scale if (scale > 0 and math.isfinite(scale)) else 1.0
    for spp, means in levels:
        with np.errstate(all="ignore"):
            d = _masked(means, mask) - r[None]
            s0 = float(np.max(np.abs(d))) if d.size else 0.0
            if not math.isfinite(s0):
                return CheckResult.skip(name, "non-finite batch means (NaN or Inf in the images, or errors beyond "
                                              "float64): the finite check judges the renderer", alpha)
            if s0 == 0:
                raise ValueError("convergence_rate: zero error at a level (exact estimator); nothing to fit")
            # per batch MSE / s0^2 (squares neither overflow nor underflow); log MSE adds 2 log s0
            e = ((d / s0) ** 2).mean(axis=(1, 2))
        mse = float(e.mean())
        rel = e / mse
        var_log = float(rel.var(ddof=1) / len(e))          # Var(log MSE) by the delta method
        xs.append(math.log(spp))
        ys.append(math.log(mse) + 2.0 * math.log(s0) - math.log(scale))   # log relative MSE
        ws.append(1.0 / max(var_log, 1e-300))
    x, y, w = np.array(xs), np.array(ys), np.array(ws)
    xm = np.sum(w * x) / w.sum()
    ym = np.sum(w * y) / w.sum()
    sxx = np.sum(w * (x - xm) ** 2)
    if not (sxx > 0 and math.isfinite(sxx) and math.isfinite(ym)):
        return CheckResult.skip(name, "the levels carry no information on the slope (one spp, or weights beyond "
                                      "float64)", alpha)
    slope_mse = float(np.sum(w * (x - xm) * (y - ym)) / sxx)
    se_mse = math.sqrt(1.0 / sxx)
    slope, se = slope_mse / 2, se_mse / 2
    z = (slope + 0.5) / se
    p = 2 * D.norm_sf(abs(z))
    zc = D.norm_isf(alpha / 2)
    ci = (slope - zc * se, slope + zc * se)
    msg = f"RMSE slope {slope:.3f} +- {se:.3f} (expected -0.5), CI [{ci[0]:.3f}, {ci[1]:.3f}]"
    if p <= alpha and slope > -0.5:
        msg += ": shallower than N^-1/2 (a bias floor)"
    return CheckResult(name, z, p, alpha, p > alpha, msg, bias=slope + 0.5, ci=(ci[0] + 0.5, ci[1] + 0.5),
                       bias_unit="slope", detectable_bias=detectable_bias(se, None, alpha),
                       extra={"slope": slope, "se": se, "levels": [int(math.exp(v) + 0.5) for v in xs]})


def seed_check(means, seeds, reference=None, mask=None, *, name: str = "seeds") -> CheckResult:
    """Different seeds must give different images, unless the image is exact
    (an estimator with zero variance, e.g. any correct one on the mirror
    furnace, repeats itself by right). A renderer that repeats a *wrong or
    noisy* image whatever the seed makes every batch-means test meaningless."""
    distinct_seeds = len(set(seeds))
    x = means.reshape(means.shape[0], -1)
    if not np.all(np.isfinite(x)):
        return CheckResult.skip(name, "cannot compare the seeds' images: they hold NaN or infinite values "
                                      "(the finite check fails)", 0.0)
    same = distinct_seeds > 1 and all(np.array_equal(x[0], x[i]) for i in range(1, len(x)))
    exact = False
    if same and reference is not None:
        m = means[0][mask] if mask is not None else means[0]
        r = reference[mask] if mask is not None else reference
        exact = bool(np.all(np.abs(m - r) <= 1e-4 * np.maximum(np.abs(r), 1e-300)))
    ok = (not same) or exact
    if not same:
        msg = f"{len(x)} batches with {distinct_seeds} seeds differ"
    elif exact:
        msg = f"{len(x)} batches identical across seeds, and exact: a zero-variance estimator"
    elif not np.any(x):
        msg = (f"{len(x)} batches with {distinct_seeds} seeds are all zero where the answer is not: the renderer "
               "renders black whatever the seed")
    else:
        msg = f"{len(x)} batches with {distinct_seeds} seeds are bit-identical: the renderer ignores its seed"
    return CheckResult(name, float(same), 1.0 if ok else 0.0, 0.0, ok, msg)


def _where(first: dict | None) -> str:
    if not first:
        return ""
    at = f"pixel (row {first['row']}, column {first['col']})"
    if first.get("sample") is not None:
        at += f", sample {first['sample']}"
    return f"; the first at {at} of the batch with seed {first['seed']}"


def nonfinite_check(count: int, total: int, *, name: str = "finite", unit: str = "samples",
                    first: dict | None = None) -> CheckResult:
    """Deterministic: every sample (for a renderer that counts them) or pixel value (for one that
    returns images: ``unit='pixel values'``) finite; ``first``: where the first one was
    ({seed, row, col[, sample]})."""
    ok = count == 0
    return CheckResult(name, float(count), 1.0 if ok else 0.0, 0.0, ok,
                       f"{count} of {total} {unit} were NaN or infinite{_where(first)}" if count
                       else f"all {total} {unit} finite", extra={"first": first} if first else {})


def sample_range_check(negative: int, huge: int, total: int, above: float, *, unit: str = "samples",
                       first_negative: dict | None = None, first_huge: dict | None = None,
                       name: str = "sample-range", nonfinite: int = 0,
                       judge_negative: bool = True) -> CheckResult:
    """Deterministic: no sample (or pixel value, for a renderer that returns images) negative --
    radiance and every unbiased estimator of it are non-negative -- and none above ``above``
    (``Scene.absurd_sample``: 1e12 x the scene's largest emission). The statistic is the count
    of both; ``extra`` has each count, its fraction and where the first was. Only finite values
    are judged (``nonfinite`` of the ``total`` are the finite check's): none finite is a SKIP.
    ``judge_negative=False`` (pixel values of an image renderer: a reconstruction filter with
    negative lobes, or noise about a zero answer, makes them legitimately) reports negative values
    without failing on them."""
    finite = total - nonfinite
    if finite <= 0:
        return CheckResult.skip(name, f"no finite {unit} to judge (the finite check fails)", 0.0)
    ok = (negative == 0 or not judge_negative) and huge == 0
    parts = []
    if negative:
        parts.append(f"{negative} of {total} {unit} negative ({negative / total:.2g}){_where(first_negative)}"
                     + ("" if judge_negative else " (reported, not judged: filters with negative lobes make them)"))
    if huge:
        parts.append(f"{huge} of {total} {unit} above {above:.3g} ({huge / total:.2g}){_where(first_huge)}")
    msg = "; ".join(parts) if parts else f"all {finite} finite {unit} in [0, {above:.3g}]"
    return CheckResult(name, float(negative + huge), 1.0 if ok else 0.0, 0.0, ok, msg,
                       extra={"negative": int(negative), "huge": int(huge), "total": int(total), "above": above,
                              "first_negative": first_negative, "first_huge": first_huge})


def pixel_range(means, seeds, above: float) -> tuple:
    """(negative count, huge count, first negative, first huge) over the pixel values of batch
    means (B, H, W, 3): a value counts once per pixel if any channel is out of range."""
    m = np.asarray(means)
    with np.errstate(invalid="ignore"):
        neg = np.isfinite(m).all(-1) & (m < 0).any(-1)
        big = np.isfinite(m).all(-1) & (m > above).any(-1)

    def first(mask):
        if not mask.any():
            return None
        b, r, c = (int(x) for x in np.argwhere(mask)[0])
        return {"seed": int(seeds[b]), "row": r, "col": c}
    return int(neg.sum()), int(big.sum()), first(neg), first(big)
