"""The convergence check: the error falls as N^-1/2."""
from __future__ import annotations

import math

import numpy as np

from .. import distributions as D
from ..power import detectable_bias
from ..result import CheckResult
from ._base import _masked

__all__ = ["convergence_rate"]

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
