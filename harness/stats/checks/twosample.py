"""Two-sample tests: a renderer against a second renderer on the same scene (Welch, on the image
mean and per pixel)."""
from __future__ import annotations

import math

import numpy as np

from .. import distributions as D
from ..multiple import sidak
from ..power import detectable_bias
from ..result import CheckResult
from ._base import ROUNDING, _masked, _t_crit, _t_to_z, _tol_p, _welch
from .shape import normality

__all__ = ["welch_global", "welch_pixels", "two_stage_terms", "two_stage_p"]

def welch_global(means_a, means_b, mask, alpha: float, *, tolerance: float = 0.0,
                 name: str = "welch-image-mean", spread_batches: tuple | None = None) -> CheckResult:
    """Welch two-sample test of the per-batch masked image totals (averaged
    over channels, relative to b's mean) of two renderers. Exact under any
    pixel correlation; Welch-Satterthwaite dof.

    ``spread_batches`` (B0_a, B0_b): each side's batch count was chosen from the spread of its
    first B0 batches (precision rounds sized by it: Stein's two-stage design on each side), so
    each side's variance is read from those batches alone, on B0 - 1 dof, and the difference of
    the means of all the batches over sqrt(s1_a^2 / N_a + s1_b^2 / N_b) is referred to the
    Behrens-Fisher distribution (:func:`distributions.bf_sf`: w_a T_a + w_b T_b with the weights
    those two terms' shares) instead of Welch's t. Each side's mean given its first spread is
    normal with variance sigma^2 / N whatever N that spread chose, so the statistic is that
    distribution exactly where N follows s1^2 (Chapman's test) and conservative where N is fixed
    (the Behrens-Fisher test); Welch's t on all the batches was 1.2-1.7x nominal there
    (``benchmarks/welch_two_stage.py``). Without a tolerance only (the rounds do not run with one)."""
    if not np.any(mask):
        return CheckResult.skip(name, "no pixel where the reference is exact", alpha)
    if min(len(means_a), len(means_b)) < 2:
        return CheckResult.skip(name, f"{min(len(means_a), len(means_b))} batch on a side: a two-sample test needs "
                                      "two on each (the spread of each side's batch means)", alpha)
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
    if spread_batches is not None and tolerance == 0:
        return _two_stage(ga, gb, s0, spread_batches, alpha, name)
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


def two_stage_terms(ga, gb, first: tuple) -> tuple:
    """(difference of the means, its se, the Behrens-Fisher dof and weights or None where the se
    is 0, Welch-Satterthwaite's dof for reading) of two sides' per-batch values, each side's
    variance from its first ``first[i]`` batches (None: all of them), on their dof."""
    terms = []
    for g, b0 in zip((ga, gb), first):
        g = np.asarray(g, float)
        k = len(g) if b0 is None else max(2, min(int(b0), len(g)))
        terms.append((float(np.var(g[:k], ddof=1)) / len(g), k - 1))
    (va, fa), (vb, fb) = terms
    diff, se = float(np.mean(ga) - np.mean(gb)), math.sqrt(va + vb)
    if se == 0 or not (math.isfinite(se) and math.isfinite(diff)):
        return diff, se, None, None
    bf = {"dof": [fa, fb], "weights": [math.sqrt(va) / se, math.sqrt(vb) / se]}
    return diff, se, bf, (va + vb) ** 2 / (va ** 2 / fa + vb ** 2 / fb)


def two_stage_p(diff: float, se: float, bf: dict | None) -> float:
    """Two-sided p of :func:`two_stage_terms`'s difference (Behrens-Fisher); 0 where a value is
    not finite (a NaN is never a PASS), 1 or 0 at zero spread (the difference exact or not)."""
    if bf is None:
        return 1.0 if (se == 0 and abs(diff) <= ROUNDING) else 0.0
    (fa, fb), (ua, ub) = bf["dof"], bf["weights"]
    return min(1.0, 2.0 * D.bf_sf(abs(diff) / se, fa, fb, ua, ub))


def _two_stage(ga, gb, s0: float, first: tuple, alpha: float, name: str) -> CheckResult:
    """welch_global's test on each side's first batches' spread (its ``spread_batches``)."""
    diff, se, bf, dof = two_stage_terms(ga / s0, gb / s0, first)
    diff, se = diff * s0, se * s0
    p = two_stage_p(diff, se, bf)
    t = diff / se if se > 0 else 0.0
    if bf is not None:
        (fa, fb), (ua, ub) = bf["dof"], bf["weights"]
        q = D.bf_isf(alpha / 2, fa, fb, ua, ub)
        ci = (diff - q * se, diff + q * se)
        added = len(ga) > fa + 1 or len(gb) > fb + 1
        used = (f"the spreads of the first {fa + 1} and {fb + 1} of the {len(ga)} and {len(gb)} batches "
                "(Behrens-Fisher: " + ("the batches after those were added for precision)" if added else
                                      "the precision rounds read those spreads and added none)"))
    else:
        ci, used = (diff, diff), "zero spread"
    det = detectable_bias(se, dof, alpha, bf=bf)
    na, nb = normality(ga), normality(gb)
    return CheckResult(name, t, p, alpha, p > alpha,
                       f"difference {diff:+.3g} (relative), CI [{ci[0]:+.3g}, {ci[1]:+.3g}], t = {t:.3g} on {used}",
                       dof=dof, detectable_bias=det, bias=diff, ci=ci, tolerance=0.0, se=se,
                       extra={"normality": na if na["p"] <= nb["p"] else nb,
                              **({"behrens_fisher": bf} if bf is not None else {})})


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
