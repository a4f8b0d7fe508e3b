"""Variance checks: per-sample variance against theory's closed form, an ordering theory asserts
between two estimators, and zero variance where theory says an estimator is exact."""
from __future__ import annotations

import math

import numpy as np

from .. import distributions as D
from ..power import detectable_bias
from ..result import CheckResult
from ._base import ROUNDING, _masked, _t_crit, _tol_p, _welch

__all__ = ["variance_test", "variance_test_samples", "variance_ordering", "zero_variance"]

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
