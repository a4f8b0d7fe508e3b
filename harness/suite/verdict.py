"""From batches to a verdict: each check's rows, the variance orderings and
two-sample comparisons, Holm over the suite, diagnostics where a check fails.

Every statistical p-value of a run is decided together (Holm-Bonferroni at the
run's alpha); deterministic checks (finite samples, zero variance, seeds)
decide on their own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..batch import stack
from ..io.exr import write_zmap
from ..stats import checks, multiple
from ..stats.result import CheckResult
from .plan import LEVELS, level_purpose

__all__ = ["Row", "Verdict", "CaseData", "case_rows", "pair_row", "comparison_rows", "decide", "write_diagnostics"]


@dataclass(frozen=True)
class Row:
    case: str
    check: CheckResult
    adjusted_p: float | None = None
    status: str = "PASS"          # PASS / FAIL / SKIP
    diagnostics: str = ""


@dataclass
class Verdict:
    rows: list
    alpha: float
    target_bias: float
    run_id: str
    seconds: float = 0.0
    notes: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(r.status != "FAIL" for r in self.rows)

    def counts(self) -> dict:
        out = {"PASS": 0, "FAIL": 0, "SKIP": 0}
        for r in self.rows:
            out[r.status] += 1
        return out


class CaseData(NamedTuple):
    """What the checks of one case read: the case, its main batches stacked, the catalogue
    entry, the reference, the scene, the pilot stack, and every rendered batch of the run
    (keyed (case, purpose, index): the convergence levels are there)."""
    case: object
    st: object
    entry: object
    ref: object
    scene: object
    pilot: object
    batches: dict


def skip_row(name: str, check: str, reason: str, alpha: float) -> Row:
    return Row(name, CheckResult.skip(check, reason, alpha), status="SKIP")


def case_rows(d: CaseData, prof, settings) -> list:
    """The rows of one rendered case: finite samples, seeds (other renderers), then its checks."""
    c, st, ref = d.case, d.st, d.ref
    rows = [Row(c.name, checks.nonfinite_check(st.nonfinite, st.n * st.spp * ref.mask.size))]
    if c.spec.kind != "reference":
        rows.append(Row(c.name, checks.seed_check(st.means, st.seeds, ref.value, ref.mask)))
    for chk in c.checks:
        rows += run_check(chk, d, prof, settings)
    return rows


def run_check(chk: str, d: CaseData, prof, settings) -> list:
    c, st, e, ref, scene, pilot = d.case, d.st, d.entry, d.ref, d.scene, d.pilot
    alpha, tolerance, target_bias = settings.alpha, settings.tolerance, settings.target_bias
    if chk == "unbiased":
        r = checks.global_mean_test(st.means, ref.value, ref.mask, alpha, tolerance=tolerance)
        if r.detectable_bias is not None and r.detectable_bias > target_bias + tolerance:
            r = replace(r, message=r.message + f"; target {target_bias:g} not reached (spp capped at {st.spp})")
        return [Row(c.name, r)]
    if chk == "pixels":
        if pilot is None:
            return [skip_row(c.name, "pixels", "no pilot", alpha)]
        if not c.independent_pixels:
            return [skip_row(c.name, "pixels", "the renderer does not guarantee independent pixels "
                                               "(--independent-pixels to combine pixel tests)", alpha)]
        skew = pilot.skewness
        if skew is None:
            # no third moments: the pooled skewness of standardised batch means of
            # the main batches, scaled to one sample (a single number for the image)
            skew = st.batch_mean_skewness() * math.sqrt(st.spp)
        ok, why = checks.pixel_skew_ok(skew, st.n * st.spp)
        if not ok:
            return [skip_row(c.name, "pixels", why, alpha)]
        testable = checks.testable_pixels(pilot.means, ref.value, ref.mask, pilot.variances, st.spp)
        chi, mz = checks.pixel_tests(st.means, ref.value, ref.mask, alpha, testable=testable)
        return [Row(c.name, chi), Row(c.name, mz)]
    if chk == "variance":
        sig = e.variance(c.variant, scene, ref.measurement)
        if st.variances is None:
            return [skip_row(c.name, "variance", "renderer reports no per-sample moments", alpha)]
        if not np.any(sig[ref.mask] > 0):
            return [Row(c.name, checks.zero_variance(st.means, st.variances, ref.value, ref.mask))]
        return [Row(c.name, checks.variance_test(st.variances, sig, ref.mask, alpha))]
    if chk == "zero-variance":
        return [Row(c.name, checks.zero_variance(st.means, st.variances, ref.value, ref.mask))]
    if chk == "convergence":
        levels = []
        for lv in reversed(LEVELS):
            got = [d.batches.get((c.key, level_purpose(lv), i)) for i in range(prof.batches)]
            if any(b is None for b in got):
                return [skip_row(c.name, "convergence", "missing level batches", alpha)]
            s = stack(got)
            levels.append((s.spp, s.means))
        levels.append((st.spp, st.means))
        return [Row(c.name, checks.convergence_rate(levels, ref.value, ref.mask, alpha))]
    raise ValueError(f"unknown check {chk!r}")


def pair_row(p, stacks, skips, refs, alpha) -> Row:
    """The variance ordering theory asserts between two cases."""
    a, b = stacks.get(p.lo.key), stacks.get(p.hi.key)
    if skips.get(p.lo.key) or skips.get(p.hi.key):
        return skip_row(p.name, "variance-order", skips[p.lo.key] or skips[p.hi.key], alpha)
    if a is None or b is None or a.variances is None or b.variances is None:
        return skip_row(p.name, "variance-order", "needs per-sample variances of both", alpha)
    _, ref = refs[p.lo.key]
    margin = 0.0
    if p.margin == "veach":
        # one sample per technique: V_bal <= V_i + (1/min n_i - 1/sum n_i) mu^2 = V_i + mu^2 / 2
        margin = float(np.mean(ref.value[ref.mask] ** 2) / 2)
    r = checks.variance_ordering(a.variances, b.variances, ref.mask, alpha, margin=margin,
                                 name="variance-order" + ("-veach" if p.margin == "veach" else ""))
    return Row(p.name, r)


def comparison_rows(a_case, b_case, stacks, skips, refs, settings) -> list:
    """Two-sample tests of a case against a second renderer on the same scene."""
    alpha = settings.alpha
    a, b = stacks.get(a_case.key), stacks.get(b_case.key)
    label = f"{a_case.name}  vs  {b_case.renderer}"
    if a is None or b is None:
        why = skips.get(a_case.key) or skips.get(b_case.key) or "a side failed to render"
        return [skip_row(label, "welch", why, alpha)]
    mask = refs[a_case.key][1].mask
    rows = [Row(label, checks.welch_global(a.means, b.means, mask, alpha, tolerance=settings.tolerance))]
    if a_case.independent_pixels:
        rows.append(Row(label, checks.welch_pixels(a.means, b.means, mask, alpha)))
    return rows


def decide(rows: list, alpha: float) -> list:
    """Holm over every statistical p-value (a check with alpha > 0); deterministic checks
    (alpha 0) decide on their own."""
    rows = list(rows)
    stat_idx = [i for i, r in enumerate(rows) if r.status != "SKIP" and r.check.alpha > 0]
    reject, adj = multiple.holm([rows[i].check.p_value if np.isfinite(rows[i].check.p_value) else 0.0
                                 for i in stat_idx], alpha)
    for j, i in enumerate(stat_idx):
        rows[i] = replace(rows[i], adjusted_p=float(adj[j]), status="FAIL" if reject[j] else "PASS")
    for i, r in enumerate(rows):
        if r.status != "SKIP" and r.check.alpha == 0:
            rows[i] = replace(r, status="PASS" if r.check.passed else "FAIL")
    return rows


def write_diagnostics(rows, out_dir) -> list:
    """Writes the z-map of every failing per-pixel check to ``out_dir`` and names it in its row."""
    out = []
    d = Path(out_dir)
    for r in rows:
        if r.status == "FAIL" and "z" in r.check.maps:
            d.mkdir(parents=True, exist_ok=True)
            safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in f"{r.case}-{r.check.name}")
            path = write_zmap(r.check.maps["z"], d / f"{safe}.exr")
            r = replace(r, diagnostics=str(path))
        out.append(r)
    return out
