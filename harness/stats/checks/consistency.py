"""Whether a consistent estimator's bias vanishes as its samples grow, and how fast.

A consistent (not unbiased) estimator -- Metropolis with its start-up, vertex merging with a
radius that shrinks over the passes, a clamp that rises with the samples -- has an expected image
that differs from the answer at every finite N and converges to it. Its question is not "is it
biased?" (it is, at each N) but "does the bias vanish, and how fast?". From a ladder of sample
counts N_k, 4x apart, each rung B independent batches of N_k samples per pixel:

* each rung's bias b_k (the image-mean statistic of :func:`~.mean.global_mean_test`: the relative
  error of the masked image total, averaged over channels) and its standard error s_k across the
  rung's batches;
* the fit b(N) = c0 + c1 N^-a by weighted least squares (weights 1 / s_k^2): for each rate a on
  a grid from ``RATE_MIN`` to 3 the linear fit in c0, c1 with its standard errors, the best a,
  and the rates the data allow (a profile confidence set);
* the limit test H0: c0 = 0, rejected only if it is for every allowed rate (a union test: valid
  whatever a is); a rejection is INCONSISTENT;
* the trend test H0: the bias does not change with N (the slope of b on log N); a rejection with
  the limit shown within the target is CONSISTENT, with the rate a, its allowed range and the N
  from which |b| stays below the target; no trend, the flat bias within the target at its power:
  UNBIASED.

The verdict (:func:`harness.suite.verdict.decide`) decides the limit test with Holm over the run
and the rest at Holm's strictest threshold; this module returns the numbers.
"""
from __future__ import annotations

import math

import numpy as np

from .. import distributions as D
from ..result import CheckResult
from .mean import per_batch_relative

__all__ = ["rung_biases", "fit_power_law", "consistency_test", "RATE_GRID", "RATE_MIN"]

RATE_MIN = 0.25
"""The slowest decay the verdict tells apart from a constant: over a ladder 64x wide a bias
falling as N^-0.25 shrinks 2.8x, one falling as N^-0.05 only 19%, which no finite ladder tells
from a bias that stays. A bias falling slower than N^-RATE_MIN counts as one that stays."""
RATE_GRID = np.linspace(RATE_MIN, 3.0, 276)
"""The rates a the fit considers."""


def rung_biases(levels, reference, mask) -> list:
    """[(N, b, se, B)] for ``levels`` = [(spp, means (B, H, W, 3))], in increasing N."""
    out = []
    for spp, means in sorted(levels, key=lambda x: x[0]):
        g, _, _ = per_batch_relative(means, reference, mask)
        B = len(g)
        out.append((float(spp), float(np.mean(g)), float(np.std(g, ddof=1) / math.sqrt(B)) if B > 1 else math.inf, B))
    return out


def _linear(x, b, w, *, cov_out=None):
    """Weighted least squares of b = c0 + c1 x with known errors: (c0, c1, se_c0, se_c1, chi2);
    ``cov_out``: a list that receives the 2x2 covariance of (c0, c1)."""
    X = np.stack([np.ones_like(x), x], 1)
    A = (X.T * w) @ X
    try:
        cov = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return math.nan, math.nan, math.inf, math.inf, math.inf
    c = cov @ ((X.T * w) @ b)
    r = b - X @ c
    if cov_out is not None:
        cov_out.append(cov)
    return float(c[0]), float(c[1]), float(math.sqrt(max(cov[0, 0], 0.0))), float(math.sqrt(max(cov[1, 1], 0.0))), \
        float(np.sum(w * r * r))


BAND_POINTS = 33
"""Sample counts at which the fit's band is tabulated (log-spaced from half the lowest rung to 16x
the highest)."""


def fit_power_law(rungs, alpha: float = 0.01) -> dict:
    """The fit b(N) = c0 + c1 N^-a of ``rungs`` (from :func:`rung_biases`) for every rate a of
    :data:`RATE_GRID` (the linear fit in c0, c1 with the rungs' errors known), the best a, and the
    rates the data allow: those whose chi-square is within the chi-square(1) quantile at 1 - alpha
    of the best (a profile confidence set for a). Rungs with no spread weigh as if their error
    were 1e-3 of the largest one's."""
    N = np.array([r[0] for r in rungs])
    b = np.array([r[1] for r in rungs])
    s = np.array([r[2] for r in rungs])
    top = float(np.max(s[np.isfinite(s)])) if np.any(np.isfinite(s)) else 1.0
    s = np.where(np.isfinite(s) & (s > 0), s, max(top * 1e-3, 1e-300))
    w = 1.0 / s ** 2
    covs: list = []
    fits = [(float(a), *_linear(N ** -a, b, w, cov_out=covs)) for a in RATE_GRID]
    if len(covs) != len(fits):
        covs = [np.full((2, 2), np.inf)] * len(fits)
    best = min(fits, key=lambda f: f[5])
    limit = best[5] + float(D.chi2_isf(alpha, 1))
    keep = [i for i, f in enumerate(fits) if f[5] <= limit]
    allowed = [fits[i] for i in keep]
    # the band: at each N, the extremes over the allowed rates of b(N) -+ z se(b(N)) (the union of
    # each allowed rate's pointwise band at 1 - alpha)
    z = float(D.norm_isf(alpha / 2))
    grid = np.geomspace(N.min() / 2, N.max() * 16, BAND_POINTS)
    lo_b, hi_b = np.full(BAND_POINTS, np.inf), np.full(BAND_POINTS, -np.inf)
    for i in keep:
        a, c0, c1 = fits[i][0], fits[i][1], fits[i][2]
        x = grid ** -a
        v = covs[i][0, 0] + 2 * x * covs[i][0, 1] + x * x * covs[i][1, 1]
        m, h = c0 + c1 * x, z * np.sqrt(np.maximum(v, 0.0))
        lo_b, hi_b = np.minimum(lo_b, m - h), np.maximum(hi_b, m + h)
    # the trend: the slope of b on log N (valid whatever the shape of the decay; 0 under no trend)
    _, slope, _, se_slope, _ = _linear(np.log(N), b, w)
    flat = float(np.sum(w * b) / np.sum(w))
    return {"a": best[0], "c0": best[1], "c1": best[2], "se_c0": best[3], "se_c1": best[4], "chi2": best[5],
            "allowed": [{"a": f[0], "c0": f[1], "c1": f[2], "se_c0": f[3]} for f in allowed],
            "rate_range": [allowed[0][0], allowed[-1][0]], "slope_log_n": slope, "se_slope": se_slope,
            "flat": flat, "se_flat": float(1.0 / math.sqrt(np.sum(w))),
            "band": {"n": grid.tolist(), "lo": lo_b.tolist(), "hi": hi_b.tolist(), "level": 1 - alpha}}


def _two_sided_t(z: float, dof: int) -> float:
    return float(min(1.0, 2.0 * D.t_sf(abs(z), dof))) if math.isfinite(z) else 0.0


def consistency_test(levels, reference, mask, alpha: float, *, target: float, name: str = "consistency") -> CheckResult:
    """The consistency check's row (see the module): its statistic and p-value are the limit
    test's (c0 = 0, at the rate the data allow that is least against it), its bias the limit c0
    with its standard error, in relative units. Every z is referred to Student's t on B - 1
    degrees of freedom (B the fewest batches of a rung: each rung's standard error is estimated
    from its B batches, and the fit's dof lie between B - 1 and the sum; the smaller is the
    conservative side). ``extra`` has the rungs with their own p-values, the fit (its best rate,
    the rates the data allow, the goodness of fit), the trend test's p-value and direction, and
    the N at which |b(N)| falls below ``target`` on the best fit; the verdict labels the row
    from these (:func:`harness.suite.verdict.decide`)."""
    if not np.any(mask):
        return CheckResult.skip(name, "no pixel where the reference is exact", alpha)
    rungs = rung_biases(levels, reference, mask)
    if len(rungs) < 4:
        return CheckResult.skip(name, f"a ladder of at least 4 sample counts is needed, got {len(rungs)}", alpha)
    if not all(math.isfinite(r[1]) for r in rungs):
        return CheckResult.skip(name, "non-finite batch means: the finite check judges the renderer", alpha)
    dof = max(1, min(r[3] for r in rungs) - 1)
    f = fit_power_law(rungs, alpha)
    # the trend (does the bias change with N?), and whether |b| falls: the slope's sign against the bias's
    z_trend = f["slope_log_n"] / f["se_slope"] if f["se_slope"] > 0 and math.isfinite(f["se_slope"]) else 0.0
    p_trend = _two_sided_t(z_trend, dof)
    low = rungs[0][1]
    falling = bool(f["slope_log_n"] != 0 and low != 0 and math.copysign(1.0, f["slope_log_n"]) != math.copysign(1.0, low))
    # the limit: c0 = 0 is rejected only if it is for every rate the data allow (a union test)
    ps = [_two_sided_t(g["c0"] / g["se_c0"], dof) if g["se_c0"] > 0 and math.isfinite(g["se_c0"]) else 1.0
          for g in f["allowed"]]
    p0 = max(ps)
    worst = f["allowed"][int(np.argmax(ps))]
    c0, se0 = f["c0"], max(g["se_c0"] for g in f["allowed"])
    zc = float(D.t_isf(alpha / 2, dof))
    lo = min(g["c0"] - zc * g["se_c0"] for g in f["allowed"])
    hi = max(g["c0"] + zc * g["se_c0"] for g in f["allowed"])
    room = target - abs(c0)
    n_target = (abs(f["c1"]) / room) ** (1.0 / f["a"]) if room > 0 and f["a"] > 0 and f["c1"] != 0 else math.nan
    # the power law's goodness of fit: chi2 / (R - 3) (c0, c1 and a fitted) against F(R - 3, B - 1), the
    # rungs' variances being estimated from B batches each; a ladder the model does not describe cannot
    # be extrapolated
    fit_dof = len(rungs) - 3
    p_fit = float(D.f_sf(f["chi2"] / fit_dof, fit_dof, dof)) if fit_dof > 0 else 1.0
    rung_rows = [{"spp": r[0], "bias": r[1], "se": r[2], "batches": r[3],
                  "p": _two_sided_t(r[1] / r[2], max(1, r[3] - 1)) if r[2] > 0 and math.isfinite(r[2]) else
                  (1.0 if r[1] == 0 else 0.0)} for r in rungs]
    hi_rate = f["rate_range"][1]
    rate_txt = (f"{f['a']:.2f} (allowed {f['rate_range'][0]:.2f} to "
                + (f"{hi_rate:.2f}" if hi_rate < RATE_GRID[-1] else f"{RATE_GRID[-1]:.0f} or more") + ")")
    msg = (f"limit c0 {c0:+.3g} (CI over the rates the data allow [{lo:+.3g}, {hi:+.3g}]); bias at N: "
           + ", ".join(f"{int(r[0])}: {r[1]:+.3g}" for r in rungs)
           + f"; rate a = {rate_txt}, trend p = {p_trend:.2g}")
    return CheckResult(name, float(worst["c0"] / worst["se_c0"]) if worst["se_c0"] > 0 else 0.0, p0, alpha,
                       p0 > alpha, msg, dof=dof, bias=c0, ci=(lo, hi), bias_unit="relative-limit", se=se0,
                       extra={"rungs": rung_rows, "fit": {k: v for k, v in f.items() if k != "allowed"},
                              "p_trend": p_trend, "falling": falling,
                              "p_fit": p_fit, "rate": f["a"], "rate_range": f["rate_range"],
                              "n_below_target": n_target, "target": target, "rate_min": RATE_MIN})
