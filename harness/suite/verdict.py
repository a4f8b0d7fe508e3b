"""From batches to a verdict: each check's rows, the variance orderings and
two-sample comparisons, Holm over the suite, diagnostics where a check fails.

Every statistical p-value of a run is decided together (Holm-Bonferroni at the
run's alpha); deterministic checks (finite samples, zero variance, seeds)
decide on their own. A bias test that does not reject is a PASS only if it
could have seen the bias the run promised: its detectable bias, recomputed
from the final data at Holm's strictest threshold alpha / m (the level a lone
biased case must reach) with 99% power, is within the target; with a
practical tolerance, only if the data show the bias within it. Otherwise the
row is INCONCLUSIVE and says how many samples it would need.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import EXIT_CODES
from ..io.exr import safe_name, write_zmap
from ..stats import checks, multiple
from ..stats.distributions import norm_isf, t_isf
from ..stats.power import detectable_bias
from .registry import pixel_skew_problem, run_check
from .rows import STATUSES, CaseData, Row, skip_row

__all__ = ["STATUSES", "EXIT_CODES", "Row", "Verdict", "CaseData", "case_rows", "pair_row", "comparison_rows", "decide",
           "write_diagnostics", "skip_row"]


@dataclass
class Verdict:
    rows: list
    alpha: float
    target_bias: float
    run_id: str
    seconds: float = 0.0
    notes: list = field(default_factory=list)
    images: dict = field(default_factory=dict)     # case name -> its multi-layer EXR (harness.suite.images)
    # case name -> (the BatchStack its checks read, its Reference): in memory only, for a command's
    # own analysis of the run (furnace diagnose's regions); never stored
    data: dict = field(default_factory=dict, repr=False, compare=False)
    # case name -> its summary for comparisons (harness.compare.case_stats): stored, a baseline's content
    stats: dict = field(default_factory=dict, repr=False, compare=False)
    # case name -> its plan (batches, spp, what set the spp, predicted seconds, the information limit)
    plans: dict = field(default_factory=dict, repr=False, compare=False)
    # with --budget: the budget, which cases it verified and what the left-out ones would need
    budget: dict | None = field(default=None, repr=False, compare=False)

    @property
    def passed(self) -> bool:
        """No check failed (inconclusive rows are not failures; see ``exit_code``)."""
        return all(r.status != "FAIL" for r in self.rows)

    @property
    def exit_code(self) -> int:
        n = self.counts()
        if n["FAIL"]:
            return EXIT_CODES["fail"]
        if n["INCONCLUSIVE"] or not self.verified or (self.budget and self.budget.get("left_out")):
            return EXIT_CODES["inconclusive"]       # (cases a --budget left out were asked for, not verified)
        return 0

    @property
    def verified(self) -> bool:
        """Whether any check was judged (a run whose every check was skipped verified nothing)."""
        return any(r.status != "SKIP" for r in self.rows)

    def counts(self) -> dict:
        out = dict.fromkeys(STATUSES, 0)
        for r in self.rows:
            out[r.status] += 1
        return out

    def reached(self) -> tuple[int, int]:
        """(bias tests whose detectable bias is within the target, bias tests); a consistency row
        counts with its detectable limit (or, UNBIASED, its largest N's detectable bias)."""
        bias = [r for r in self.rows if r.promises_bias or (r.status != "SKIP" and r.check.extra.get("rungs"))]
        return sum(1 for r in bias if r.detectable is not None and r.detectable <= self.target_bias), len(bias)


def case_rows(d: CaseData, settings) -> list:
    """The rows of one rendered case: finite samples and their range (per sample where the renderer
    audits them, else pixel values), seeds (a renderer not seeded by construction), then its checks."""
    c, st, ref = d.case, d.st, d.ref
    audit = st.audit
    above = d.scene.absurd_sample
    caps = c.spec.adapter.capabilities
    if caps.audit:                              # a renderer that audits its samples, others are judged on pixels
        total = st.n * st.spp * ref.mask.size
        first = (audit or {}).get("first", {})
        fin = checks.nonfinite_check(st.nonfinite, total, first=first.get("nonfinite"))
        if audit is None:
            rng = skip_row(c.name, "sample-range", "batches without a sample audit (stored by an older furnace)",
                           settings.alpha).check
        else:
            k = audit["counts"]
            rng = checks.sample_range_check(k["negative"], k["huge"], total, audit["huge_above"],
                                            first_negative=first.get("negative"), first_huge=first.get("huge"),
                                            nonfinite=st.nonfinite)
    else:
        unit = "pixel values (of batch means)"
        total = st.n * ref.mask.size
        fin = checks.nonfinite_check(st.nonfinite, total, unit=unit)
        neg, big, fneg, fbig = checks.pixel_range(st.means, st.seeds, above)
        rng = checks.sample_range_check(neg, big, total, above, unit=unit, first_negative=fneg, first_huge=fbig,
                                        nonfinite=st.nonfinite, judge_negative=False)
    rows = [Row(c.name, fin), Row(c.name, rng, status="SKIP" if rng.skipped else "PASS")]
    if caps.reproducible != "by construction":   # different seeds must give different images
        sc = checks.seed_check(st.means, st.seeds, ref.value, ref.mask)
        rows.append(Row(c.name, sc, status="SKIP" if sc.skipped else "PASS"))
    for chk in c.checks:
        rows += run_check(chk, d, settings)
    return rows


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


def comparison_rows(a_case, b_case, stacks, skips, refs, settings, pilots=None, first_stage=None) -> list:
    """Two-sample tests of a case against a second renderer on the same scene. The per-pixel
    Welch tests, like the one-sample ones, need near-normal pixel means on both sides (each
    side's per-sample skewness from its pilot, else from its batch means): where they are not,
    the row is a SKIP with the samples it would need (a max-|z| over many pixels is where a
    skewed t's heavy tail shows first). ``first_stage`` (case key -> its batches before the
    precision rounds): a side whose batch count the rounds may have grown, from the spreads of
    its own rows and of this comparison, is read on the spread of those batches alone
    (:func:`checks.welch_global`'s ``spread_batches``), and the comparison's round reads that
    spread too, so that no batch count follows a spread the test then divides by."""
    alpha = settings.alpha
    a, b = stacks.get(a_case.key), stacks.get(b_case.key)
    label = f"{a_case.name}  vs  {b_case.renderer}"
    if a is None or b is None:
        why = skips.get(a_case.key) or skips.get(b_case.key) or "a side failed to render"
        return [skip_row(label, "welch", why, alpha)]
    mask = refs[a_case.key][1].mask
    first = tuple((first_stage or {}).get(c.key) for c in (a_case, b_case))
    rows = [Row(label, checks.welch_global(a.means, b.means, mask, alpha, tolerance=settings.tolerance,
                                           spread_batches=first if any(first) else None))]
    if a_case.independent_pixels:
        why = ""
        for case, st in ((a_case, a), (b_case, b)):
            w = pixel_skew_problem(st, (pilots or {}).get(case.key))
            why = why or (f"{case.renderer}: {w}" if w else "")
        rows.append(skip_row(label, "welch-pixels", why, alpha) if why else
                    Row(label, checks.welch_pixels(a.means, b.means, mask, alpha)))
    return rows


def decide(rows: list, settings, *, alpha: float | None = None, m: int | None = None) -> list:
    """Holm at ``alpha`` (default the run's) over every statistical p-value (a check with alpha
    > 0) of ``rows``, as one family of ``m`` tests (default: these; more when ``rows`` are the
    cases decided at an interim look, the others counting as p = 1); deterministic checks
    (alpha 0) decide on their own; then each bias test that did not reject is held to its
    promise at Holm's strictest threshold alpha / m (:func:`_promise`)."""
    alpha = settings.alpha if alpha is None else alpha
    rows = list(rows)
    stat_idx = [i for i, r in enumerate(rows) if r.status != "SKIP" and r.check.alpha > 0]
    m = len(stat_idx) if m is None else max(m, len(stat_idx))
    # a NaN p-value or statistic (NaN in the images) rejects: a check that could not compute is never a PASS
    ps = [rows[i].check.p_value if np.isfinite(rows[i].check.p_value) and not np.isnan(rows[i].check.statistic)
          else 0.0 for i in stat_idx]
    reject, adj = multiple.holm(ps + [1.0] * (m - len(stat_idx)), alpha)
    reject, adj = reject[:len(stat_idx)], adj[:len(stat_idx)]
    for j, i in enumerate(stat_idx):
        rows[i] = replace(rows[i], adjusted_p=float(adj[j]), status="FAIL" if reject[j] else "PASS")
    for i, r in enumerate(rows):
        if r.status != "SKIP" and r.check.alpha == 0:
            rows[i] = replace(r, status="PASS" if r.check.passed else "FAIL")
    threshold = alpha / max(m, 1)
    return [_promise(r, threshold, settings) if r.promises_bias else
            _consistency(r, threshold, settings) if r.check.extra.get("rungs") and r.status != "SKIP" else
            _pixel_promise(r, threshold) if r.check.extra.get("pixel_rel_se") and r.status != "SKIP" else r
            for r in rows]


def _pixel_promise(r: Row, a: float) -> Row:
    """The per-pixel test's promise at Holm's strictest threshold ``a``: the relative bias in one
    pixel (of the median tested pixel's spread) that its largest-|z| test detects with 99% power
    (Sidak over the tested pixels: each at 1 - (1 - a)^(1/K))."""
    c = r.check
    k, dof = max(int(c.extra.get("tested") or 1), 1), c.dof
    a_px = -math.expm1(math.log1p(-a) / k)
    det = detectable_bias(float(c.extra["pixel_rel_se"]), dof, a_px)
    return replace(r, detectable=det, check=replace(c, message=(
        f"{c.message}; detects a relative bias of {det:.3g} in one pixel (the median tested pixel's spread) "
        "with 99% power at the Holm threshold")))


CONSISTENCY_WORDS = ("UNBIASED", "CONSISTENT", "INCONSISTENT", "INCONCLUSIVE")
"""The consistency check's verdicts: UNBIASED and CONSISTENT are a PASS, INCONSISTENT a FAIL."""


def _labelled(r: Row, word: str, text: str, **kw) -> Row:
    c = r.check
    return replace(r, check=replace(c, message=f"{word}: {text}; {c.message}", extra={**c.extra, "verdict": word}),
                   **kw)


def _consistency(r: Row, a: float, settings) -> Row:
    """The consistency check's verdict (:mod:`harness.stats.checks.consistency`), its limit test
    decided by Holm over the run and the rest at Holm's strictest threshold ``a``:

    * INCONSISTENT (FAIL): the limit c0 = 0 rejected at every rate the data allow;
    * UNBIASED (PASS): no rung biased (each at ``a`` / rungs), no trend, and the top rung could
      have seen the target with 99% power;
    * CONSISTENT (PASS): the bias falls with N (the trend significant at ``a``, |b| shrinking)
      and the limit test could have seen a limit at the target with 99% power -- so the limit is
      within the target at 99% confidence (|c0| + z_0.99 se < the detectable limit <= target);
    * INCONCLUSIVE otherwise: the rungs do not follow c0 + c1 N^-a (goodness of fit at ``a``), a
      bias that neither stays nor is seen to fall, or too few samples for the power, with the spp
      per batch that would give it."""
    c, x = r.check, r.check.extra
    target = settings.tolerance or settings.target_bias
    rungs, dof = x["rungs"], c.dof
    det0 = detectable_bias(c.se, dof, a)
    r = replace(r, detectable=det0)
    floor = x.get("format_floor")
    def within(g):                   # |b| <= floor not rejected (a zero-variance rung: |b| <= floor itself)
        if not g["se"] > 0:
            return abs(g["bias"]) <= floor
        return checks._tol_p(g["bias"], g["se"], g["batches"] - 1, floor) > a / len(rungs)
    if floor and all(within(g) for g in rungs):
        # every rung within the rounding floor of the images' format (float32: 2.4e-7): an exact
        # estimator whose last bits are not evidence of anything, neither a bias nor a misfit
        return _labelled(replace(r, status="PASS"), "UNBIASED",
                         f"every rung within the rounding floor of the renderer's image format ({floor:.2g} relative, "
                         f"{checks.FORMAT_FLOOR_ROUNDOFFS} unit roundoffs): not evidence of a bias")
    misfit = x["p_fit"] <= a
    if misfit and (r.status == "FAIL" or x["p_trend"] <= a or any(g["p"] <= a / len(rungs) for g in rungs)):
        # (only where the verdict would extrapolate: a ladder of unbiased rungs without a trend needs no fit)
        return _labelled(r, "INCONCLUSIVE", f"the biases at the rungs do not follow c0 + c1 N^-a (goodness of fit "
                                            f"p = {x['p_fit']:.2g}): the limit cannot be extrapolated",
                         status="INCONCLUSIVE", reason="the bias ladder does not follow a power law in N")
    if r.status == "FAIL":
        return _labelled(r, "INCONSISTENT", f"the bias does not vanish as N grows (c0 = 0 rejected at every decay "
                                            f"rate from N^-{x['rate_min']:g} up that the ladder allows)")
    biased = [g for g in rungs if g["p"] <= a / len(rungs)]
    falling = x["p_trend"] <= a and x["falling"]
    top = rungs[-1]
    if not biased and x["p_trend"] > a:
        det = detectable_bias(top["se"], top["batches"] - 1, a)
        r = replace(r, detectable=det)
        if det <= target:
            return _labelled(r, "UNBIASED", f"no rung biased and no trend; the largest N could detect {det:.3g} "
                                            f"at the Holm threshold")
        return _labelled(r, "INCONCLUSIVE", f"no rung biased, but the largest N could detect only {det:.3g}",
                         status="INCONCLUSIVE", needs_spp=_needs(r, det / target),
                         reason=f"the largest N could detect {det:.4g} at the Holm threshold (alpha {a:.2g}), not "
                                f"the target {target:g}")
    r = replace(r, detectable=det0)
    if falling and det0 <= target:
        lo, hi = x["rate_range"]
        n_star = x["n_below_target"]
        when = (f"|b(N)| below the target {target:g} from N ~ {n_star:.3g} spp" if math.isfinite(n_star)
                else f"|b(N)| within the target {target:g}")
        return _labelled(r, "CONSISTENT", f"the bias falls as N^-{x['rate']:.2f} (rate {lo:.2f} to {hi:.2f}) toward "
                                          f"a limit within the target (detectable limit {det0:.3g}); {when}")
    if not falling:
        why = ("the rungs are biased and the ladder does not show the bias falling" if x["p_trend"] > a else
               "the bias grows with N")
        return _labelled(r, "INCONCLUSIVE", why + ", nor its limit away from zero at every rate it allows",
                         status="INCONCLUSIVE", needs_spp=_needs(r, det0 / max(abs(c.bias), 1e-300))
                         if abs(c.bias) > 0 else None,
                         reason=f"{why}: the limit {c.bias:+.3g} +- {c.se:.2g} is not shown away from zero")
    return _labelled(r, "INCONCLUSIVE", f"the bias falls, but the limit could be as large as {det0:.3g}",
                     status="INCONCLUSIVE", needs_spp=_needs(r, det0 / target),
                     reason=f"the limit test could detect {det0:.4g} at the Holm threshold (alpha {a:.2g}), not "
                            f"the target {target:g}")


def _promise(r: Row, a: float, settings) -> Row:
    """A bias row's detectable bias at level ``a`` (two-sided, 99% power) from its final data,
    and INCONCLUSIVE where a row that did not reject could not have seen the target bias --
    or, with a tolerance, could not show the bias within it (the equivalence bound
    |bias| + t_{1-a} se, both one-sided tests at ``a``)."""
    c = r.check
    target, tol = settings.target_bias, settings.tolerance
    se, dof = float(c.se), c.dof
    det = detectable_bias(se, dof, a, bf=c.extra.get("behrens_fisher")) + tol
    r = replace(r, detectable=det)
    if tol == 0 and c.name == "image-mean" and se > 0 and math.isfinite(se):
        # samples used over the fewest any test could use for this promise: a z test's with known
        # variance, n* = ((z_{1-a/2} + z_{0.99}) sigma / target)^2, sigma^2 = se^2 x (samples used)
        r = replace(r, over_limit=(target / ((norm_isf(a / 2) + norm_isf(0.01)) * se)) ** 2, threshold=a)
    norm = c.extra.get("normality", {})
    if r.status == "FAIL" and c.extra.get("all_zero"):
        return replace(r, status="INCONCLUSIVE",
                       reason=("every sample was zero where the answer is positive: the renderer renders black, or "
                               f"its contributions are rarer than the {r.spp} x {r.batches} samples per pixel drawn "
                               "(the data cannot tell; more samples or another technique can)"))
    px = c.extra.get("pixels")
    if px and r.spp and r.batches and c.bias_unit == "relative":
        floor = checks.unseen_event_floor(float(r.spp) * r.batches * px, a)
        r = replace(r, detectable=max(det, floor))
        if r.status == "FAIL" and 0 < c.bias <= floor:
            return replace(r, status="INCONCLUSIVE", needs_spp=int(math.ceil(math.log(1.0 / a) / (c.bias * r.batches * px))) + 1,
                           reason=(f"an excess of {c.bias:.3g} is within what events no sample reached could cause "
                                   f"(<= ln(1/alpha) / N = {floor:.3g}, N = {r.spp} spp x {r.batches} batches x "
                                   f"{px} pixels): a non-negative estimator whose rare samples are zero, not "
                                   "shown biased"))
        det = r.detectable
    dark = c.extra.get("dark")
    if r.status == "FAIL" and dark and dark["p_rest"] > a:
        return replace(r, status="INCONCLUSIVE",
                       reason=(f"in {dark['pixels']} of {dark['of']} pixels every sample was zero where the answer is "
                               f"positive (a black region, or contributions rarer than the {r.spp} x {r.batches} "
                               f"samples per pixel drawn: the data cannot tell), and the other pixels agree with the "
                               f"answer (bias {dark['bias_rest']:+.3g}, p = {dark['p_rest']:.2g})"))
    floor = c.extra.get("format_floor")
    if r.status == "FAIL" and floor and _within_floor(c, floor, a):
        # a bias the images' own format cannot represent is not evidence of one (float32: 2.4e-7)
        r = replace(r, status="PASS", check=replace(c, message=c.message + (
            f"; within the rounding floor of the renderer's image format ({floor:.2g} relative, "
            f"{checks.FORMAT_FLOOR_ROUNDOFFS} unit roundoffs): not evidence of a bias")))
        c = r.check
    if r.status == "FAIL" and norm.get("p", 1.0) <= checks.NORMALITY_ALPHA:
        why = _shape_free(c, a)
        if why:
            # the t test's calibration is in doubt, the data are not: a test that assumes nothing of
            # their shape rejects at the threshold too
            return replace(r, check=replace(c, message=c.message + "; " + why))
        # a rejection by a t test whose batch means are far from normal is not calibrated
        factor = max((norm["skewness"] / (0.1 * math.sqrt(r.batches))) ** 2 if r.batches else 1.0,
                     max(norm["kurtosis"], 0.0) / (0.1 * r.batches) if r.batches else 1.0, 1.0)
        return replace(r, status="INCONCLUSIVE", withheld=True,
                       reason=(f"batch means not near-normal (skewness {norm['skewness']:+.2f} +- "
                               f"{norm['skewness_se']:.2f}, excess kurtosis {norm['kurtosis']:+.2f} +- "
                               f"{norm['kurtosis_se']:.2f}, p = {norm['p']:.1e}): the t test is not calibrated "
                               f"with {r.batches} batches; needs ~{norm['batches']} batches, or ~{factor:.0f}x the spp "
                               "per batch (which makes each batch mean nearer normal)"))
    if r.status != "PASS":
        return r
    if tol > 0:
        bound = abs(c.bias) + (t_isf(a, dof) if dof else norm_isf(a)) * se
        if bound <= tol:
            return r
        room = tol - abs(c.bias)
        needs = _needs(r, (bound - abs(c.bias)) / room) if room > 0 else None
        return replace(r, status="INCONCLUSIVE", needs_spp=needs,
                       reason=f"|bias| <= {bound:.3g} shown at the Holm threshold, not within the tolerance {tol:g}")
    if det <= target:
        return r
    return replace(r, status="INCONCLUSIVE", needs_spp=_needs(r, det / target),
                   reason=f"could detect {det:.4g} at the Holm threshold (alpha {a:.2g}), not the target {target:g}")


def _within_floor(c, floor: float, a: float) -> bool:
    """Whether the floor turns the rejection: the t test rejects zero bias at level ``a`` and does
    not reject |bias| <= floor (the tolerance test at the floor). A row that rejected by another p
    (its skewness-corrected one) where this t test does not reject zero either is not the floor's:
    a +0.80% bias at t = 3.72 on 23 dof was once credited to a floor of 2.4e-7 so."""
    se = float(c.se or 0.0)
    if not math.isfinite(c.bias):
        return False
    if se <= 0:
        return abs(c.bias) <= floor
    return checks._tol_p(c.bias, se, c.dof, 0.0) <= a < checks._tol_p(c.bias, se, c.dof, floor)


SHAPE_FREE_GAP = 4
"""How many times their own range the batches must lie from the answer for the shape-free rule."""


def _shape_free(c, a: float) -> str:
    """For a rejected bias test whose batch means are far from normal: a reason to keep the FAIL
    that assumes nothing about their shape, or ''. Every batch lies beyond the null interval on the
    side of the bias (the sign test: p = 2^(1-B), at Holm's threshold ``a``), and the nearest one
    lies farther from it than ``SHAPE_FREE_GAP`` times the batches' own range: a skewed but correct
    renderer's batches straddle the answer, or spread over more than their distance to it, once
    its tail is drawn at all. (Measured, tests/harness/suite/test_shape_free.py: 0 such FAILs in
    20,000 runs of each correct skewed fixture, lognormal sigma up to 2 and Pareto tails down to
    alpha 1.2; with a factor of 1 instead of 4, 1 in 20,000 at lognormal sigma 2.)"""
    s = c.extra.get("signs")
    if not s or not s["batches"] or c.bias is None or not math.isfinite(c.bias):
        return ""
    side, gap = ("below", s["gap_below"]) if c.bias < 0 else ("above", s["gap_above"])
    k, n = s[side], s["batches"]
    p = checks.sign_test_p(k, n)
    if k == n and p <= a and gap > SHAPE_FREE_GAP * s["range"]:
        return (f"the batch means are not near-normal, but all {n} lie {side} the closed form"
                + (" +- the tolerance" if c.tolerance else "") + f", the nearest {gap:.3g} from it, more than "
                f"{SHAPE_FREE_GAP} times their own range {s['range']:.3g} (sign test p = {p:.1e} <= the Holm threshold "
                f"{a:.2g}): biased whatever their shape")
    return ""


def _needs(r: Row, ratio: float) -> int | None:
    """spp per batch (same batches) that shrinks the standard error by ``ratio``."""
    if r.spp is None or not np.isfinite(ratio):
        return None
    return int(math.ceil(r.spp * ratio * ratio))


def write_diagnostics(rows, out_dir) -> list:
    """Writes the z-map of every failing per-pixel check to ``out_dir`` and names it in its row."""
    out = []
    d = Path(out_dir)
    for r in rows:
        if r.status == "FAIL" and "z" in r.check.maps:
            d.mkdir(parents=True, exist_ok=True)
            path = write_zmap(r.check.maps["z"], d / f"{safe_name(f'{r.case}-{r.check.name}')}.exr")
            r = replace(r, diagnostics=str(path))
        out.append(r)
    return out
