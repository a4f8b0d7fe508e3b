"""The per-pixel tests: which pixels are testable, whether their means are near-normal, and the
chi-square and largest-|z| combinations of per-pixel t tests."""
from __future__ import annotations

import math

import numpy as np

from .. import distributions as D
from ..multiple import sidak
from ..result import CheckResult
from ._base import MAX_MEAN_SKEW, MAX_REL_SPREAD, ROUNDING, _exact, _t_to_z

__all__ = ["testable_pixels", "pixel_skew_ok", "pixel_tests"]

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
    # the promise's scale: the median tested pixel's standard error relative to its value
    rel = np.abs(se[random_px] / np.where(r[random_px] != 0, r[random_px], np.nan))
    rel = rel[np.isfinite(rel)]
    res_max = CheckResult(
        f"{name}-max-z", zmax, p_max, alpha, p_max > alpha,
        f"largest |z| = {zmax:.3g} over {m_tests} pixels (Sidak){where}",
        dof=B - 1, assumes_independent_pixels=True, maps={"z": zmap},
        extra={"pixel_rel_se": float(np.median(rel)) if rel.size else None, "tested": k})
    return res_chi, res_max
