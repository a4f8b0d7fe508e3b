"""Two-sample tests: a renderer against a second renderer on the same scene (Welch, on the image
mean and per pixel)."""
from __future__ import annotations

import numpy as np

from .. import distributions as D
from ..multiple import sidak
from ..power import detectable_bias
from ..result import CheckResult
from ._base import ROUNDING, _masked, _t_crit, _t_to_z, _tol_p, _welch
from .shape import normality

__all__ = ["welch_global", "welch_pixels"]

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
    both renderers are untestable (see :func:`pixel_tests`), and so are pixels
    where one side is constant and the other is not."""
    a, b = means_a[:, mask, :].mean(2), means_b[:, mask, :].mean(2)
    diff, se, dof = _welch(a, b)
    scale = np.maximum(np.abs(a.mean(0)), np.abs(b.mean(0)))
    zero = se <= ROUNDING * scale
    # a side constant in every batch where the other varies (all its samples zero: contributions
    # rarer than the samples it drew) is no sample of a t statistic: the z would rest on the other
    # side's spread alone and call a rare event a bias. Untested, and counted in the message.
    const = ~zero & ((a.std(0, ddof=1) <= ROUNDING * scale) | (b.std(0, ddof=1) <= ROUNDING * scale))
    off = zero | const
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(off, 0.0, diff / np.where(off, 1.0, se))
    z, p = _t_to_z(t, np.where(np.isfinite(dof) & ~off, dof, 1e6))
    p = np.where(off, 1.0, p)
    zmap = np.full(mask.shape, np.nan)
    zmap[mask] = np.where(off, np.nan, z)
    m = max(int((~off).sum()), 1)
    pm = sidak(float(p.min()), m) if p.size else 1.0
    zmax = float(np.nanmax(np.abs(zmap))) if np.any(~off) else 0.0
    nc = int(const.sum())
    return CheckResult(name, zmax, pm, alpha, pm > alpha,
                       f"largest per-pixel Welch |z| = {zmax:.3g} over {m} pixels (Sidak)"
                       + (f"; {nc} pixels untested (one side constant in every batch, the other not: contributions "
                          "rarer than its samples)" if nc else ""),
                       assumes_independent_pixels=True, maps={"z": zmap}, extra={"untested": nc})
