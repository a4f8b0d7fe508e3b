"""Two runs of a renderer side by side: did a change make it worse?

A run's cases are summarised by :func:`case_stats` -- a few numbers and the per-batch values the
tests need, no images: the relative error of each batch's image mean (against the closed form),
the per-sample relative variance of the pixels with its standard error, and each batch's render
seconds. A baseline file (``furnace baseline save``) is those summaries; a stored run or a
``--json`` verdict carries them too (``case_stats``). :func:`compare` sets two such sets side by
side, case by case:

bias
    the difference of the mean relative errors (Welch's two-sample t on the per-batch errors;
    valid whatever the pixels' correlation; a side whose summary names ``spread_batches``, its
    batch count chosen from the spread of that many, has its spread read from them and the
    difference goes to the Behrens-Fisher distribution), judged as the verdicts judge a bias: *worse* if it
    differs at the Holm threshold and the new run lies farther from the closed form, *better* if
    nearer, *same* if it does not differ and could have seen a difference of the target with 99%
    power, else *inconclusive* with what it would need.
variance
    the ratio of per-sample relative variances. Each side's estimate has a standard error that
    assumes nothing of the samples' shape (the spread of per-batch estimates where the renderer
    reports per-sample moments, else a jackknife over its batches), so the test is the
    large-sample z test of the log ratio, not the F test (which assumes normal batch means and
    is badly off for the skewed ones renderers produce): *worse* if the ratio is shown above
    1 + tolerance, *better* if shown below 1 / (1 + tolerance), *same* if its interval at the
    Holm threshold lies within both, else *inconclusive*.
time
    the ratio of seconds per sample (per pixel), Welch on the logs of the batches' times; the same
    words with ``time_tolerance``. Paired where the two sides rendered interleaved (one run:
    ``furnace compare --render``, which renders batch pairs until a slowdown of twice the
    tolerance is worse with 99% power, :func:`time_pairs_needed`); otherwise flagged, and not
    judged at all when the machines differ unless asked.
efficiency
    1 / (variance x seconds per sample), its ratio with the interval of the two it combines.

Every p-value of the comparison (one per case and measure, "differs beyond its tolerance") is
decided together, Holm at ``alpha``; a case's word is the worst of its measures (worse, then
inconclusive, then better, then same). A case in only one of the runs is listed, not dropped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import FurnaceError
from .stats import multiple
from .stats import distributions as D
from .stats.checks import per_batch_relative, two_stage_p, two_stage_terms
from .stats.checks._base import _welch as _welch_arrays
from .stats.power import bf_quantile, detectable_bias

__all__ = ["case_stats", "compare", "Comparison", "CaseComparison", "Measure", "WORDS", "BASELINE_FORMAT",
           "baseline", "load_stats", "machine_matches", "time_pairs_needed", "TIME_PROMISE"]

WORDS = ("worse", "inconclusive", "better", "same")
"""A case's and a measure's verdicts, worst first."""
BASELINE_FORMAT = "furnace-baseline/1"


def _relative_variance(st, ref) -> tuple[float, float, str]:
    """(per-sample relative variance averaged over the judged pixel-channels, its standard error,
    its source). With per-sample moments: each batch's average is one estimate (independent across
    batches); without: the variance of the batch means times spp, its error by a jackknife over
    batches (valid for any shape of the batch means and any correlation between pixels)."""
    mask = ref.mask
    r = ref.value[mask]                                    # (P, 3)
    ok = r > 0
    if not ok.any():
        return math.nan, math.nan, "none"
    if st.variances is not None:
        per = np.array([float(np.mean(v[mask][ok] / r[ok] ** 2)) for v in st.variances])
        B = len(per)
        return float(per.mean()), float(per.std(ddof=1) / math.sqrt(B)) if B > 1 else math.inf, "moments"
    x = st.means[:, mask][:, ok] / r[ok]                   # (B, K) relative batch means
    B = x.shape[0]
    if B < 3:
        return math.nan, math.nan, "none"
    v_all = float(np.mean(x.var(0, ddof=1))) * st.spp
    s1, s2 = x.sum(0), (x * x).sum(0)
    loo = []
    for b in range(B):
        m1 = (s1 - x[b]) / (B - 1)
        v = ((s2 - x[b] ** 2) - (B - 1) * m1 * m1) / (B - 2)
        loo.append(float(np.mean(v)) * st.spp)
    loo = np.array(loo)
    se = float(math.sqrt((B - 1) / B * np.sum((loo - loo.mean()) ** 2)))
    return v_all, se, "batch means (jackknife)"


def case_stats(case, st, ref, spread_batches: int | None = None) -> dict:
    """A case's summary for comparisons (JSON-ready, a few kB): its scene, renderer, size, spp and
    batches, the per-batch relative errors of the image mean, the per-sample relative variance
    with its error and source, and the per-batch render seconds. ``spread_batches``: where the
    run chose the case's batch count from the spread of its first this many image means (its
    precision rounds, Stein's design), which the bias comparison then reads its spread from."""
    g, _, _ = per_batch_relative(st.means, ref.value, ref.mask)
    v, se, src = _relative_variance(st, ref)
    return {"scene": case.scene, "renderer": case.spec.text, "size": int(case.size), "spp": int(st.spp),
            "batches": int(st.n), "pixels": int(ref.mask.size), "errors": [float(x) for x in g],
            "variance": v, "variance_se": se, "variance_source": src,
            "seconds": [float(s) for s in st.seconds],
            **({"spread_batches": int(spread_batches)} if spread_batches is not None else {})}


@dataclass(frozen=True)
class Measure:
    """One measure of one case: its name, estimate (a difference for bias, else a ratio), interval
    at the Holm threshold, p-value (differs beyond the tolerance), Holm-adjusted p, the smallest
    difference it would detect (bias: relative; ratios: as a ratio), its word and why."""
    name: str
    estimate: float
    ci: tuple
    p_value: float
    adjusted_p: float | None = None
    detectable: float | None = None
    word: str = "inconclusive"
    reason: str = ""
    judged: bool = True


@dataclass(frozen=True)
class CaseComparison:
    case: str
    word: str
    measures: tuple = ()
    base: dict | None = None
    new: dict | None = None
    note: str = ""


@dataclass
class Comparison:
    cases: list
    alpha: float
    target: float
    variance_tolerance: float
    time_tolerance: float
    time: str                       # "paired", "unpaired", "not compared"
    time_note: str = ""
    notes: list = field(default_factory=list)

    def counts(self) -> dict:
        out = dict.fromkeys(WORDS + ("only in base", "only in new"), 0)
        for c in self.cases:
            out[c.word] += 1
        return out

    @property
    def exit_code(self) -> int:
        """0: nothing worse and nothing inconclusive; 1: something worse (or newly biased); 3: inconclusive."""
        n = self.counts()
        if n["worse"]:
            return 1
        if n["inconclusive"]:
            return 3
        return 0


def _welch(a, b):
    """(difference of means, its standard error, Welch's dof; inf where both sides are constant)."""
    d, se, dof = _welch_arrays(np.asarray(a, float), np.asarray(b, float))
    return float(d), float(se), float(dof) if math.isfinite(dof) else math.inf


def _p_two(z, dof=None) -> float:
    if not math.isfinite(z):
        return 0.0
    return float(min(1.0, 2.0 * (D.t_sf(abs(z), dof) if dof and math.isfinite(dof) else D.norm_sf(abs(z)))))


def _q(a: float, dof=None) -> float:
    """The two-sided critical value at level ``a``."""
    return float(D.t_isf(a / 2, dof) if dof and math.isfinite(dof) else D.norm_isf(a / 2))


def _bias(base: dict, new: dict) -> dict:
    gb, gn = base["errors"], new["errors"]
    if len(gb) < 2 or len(gn) < 2:
        return {"skip": "fewer than 2 batches on a side"}
    first = (new.get("spread_batches"), base.get("spread_batches"))
    if any(first):
        # a side whose batch count followed its own image means' spread: that side's variance from
        # the batches before its rounds, and the Behrens-Fisher distribution (checks.welch_global)
        d, se, bf, dof = two_stage_terms(gn, gb, first)
        got = {"estimate": d, "se": se, "dof": dof, "bf": bf, "p": two_stage_p(d, se, bf)}
    else:
        d, se, dof = _welch(gn, gb)
        got = {"estimate": d, "se": se, "dof": dof, "p": _p_two(d / se, dof) if se > 0 else (1.0 if d == 0 else 0.0)}
    return {**got, "base": float(np.mean(gb)), "new": float(np.mean(gn))}


def _log_ratio(vn, sn, vb, sb) -> dict:
    if not (vn > 0 and vb > 0 and math.isfinite(sn) and math.isfinite(sb)):
        return {"skip": "no positive variance estimate on a side"}
    lr = math.log(vn / vb)
    se = math.sqrt((sn / vn) ** 2 + (sb / vb) ** 2)
    return {"log": lr, "se": se, "dof": None}


def _per_sample(x: dict) -> np.ndarray:
    return np.asarray(x["seconds"], float) / (x["spp"] * x["pixels"])


def _pair_logs(base: dict, new: dict) -> np.ndarray:
    """log(new / base) seconds per sample of each interleaved pair of batches (both timed)."""
    tb, tn = _per_sample(base), _per_sample(new)
    n = min(len(tb), len(tn))
    ok = (tb[:n] > 0) & (tn[:n] > 0)
    return np.log(tn[:n][ok]) - np.log(tb[:n][ok])


TIME_PROMISE = 2.0
"""An interleaved comparison's time promise: a slowdown of TIME_PROMISE x the time tolerance
(x1.2 at the default 10%) is *worse* with 99% power at the comparison's Holm threshold."""


def time_pairs_needed(base: dict, new: dict, alpha_thr: float, tol: float) -> int | None:
    """The fewest interleaved batch pairs with which the paired time ratio, at the spread of the
    pairs so far, keeps the time promise (:data:`TIME_PROMISE`) at ``alpha_thr``; None with fewer
    than two timed pairs. Precision-based: it reads the pairs' spread, never their mean."""
    d = _pair_logs(base, new)
    if len(d) < 2:
        return None
    sd = float(d.std(ddof=1))
    room = math.log1p(TIME_PROMISE * tol) - math.log1p(tol)
    if sd == 0.0 or room <= 0.0:
        return len(d)
    n = max(2, int(((D.norm_isf(alpha_thr / 2) + D.norm_isf(0.01)) * sd / room) ** 2))   # z, then t
    while detectable_bias(sd / math.sqrt(n), n - 1, alpha_thr) > room:
        n = max(n + 1, int(n * 1.02))
    return n


def _time(base: dict, new: dict, paired: bool = False) -> dict:
    """The log ratio of seconds per sample: Welch on the batches' logs, or, for batches rendered
    interleaved (batch i of each side one after the other), the mean of the pairs' differences."""
    tb, tn = _per_sample(base), _per_sample(new)
    if paired:
        d = _pair_logs(base, new)
        if len(d) < 2:
            return {"skip": "fewer than 2 timed pairs of batches"}
        return {"log": float(d.mean()), "se": float(d.std(ddof=1) / math.sqrt(len(d))), "dof": len(d) - 1}
    lb, ln = np.log(tb[tb > 0]), np.log(tn[tn > 0])
    if len(lb) < 2 or len(ln) < 2:
        return {"skip": "fewer than 2 timed batches on a side"}
    d, se, dof = _welch(ln, lb)
    return {"log": d, "se": se, "dof": dof}


def _tol_p(log_r: float, se: float, dof, tol: float) -> float:
    """p-value of "the ratio lies beyond [1 / (1 + tol), 1 + tol]": twice the smaller of the two
    one-sided tests at the bounds (their rejection regions are disjoint)."""
    if se <= 0:
        return 1.0 if abs(log_r) <= math.log1p(tol) else 0.0
    b = math.log1p(tol)
    z_up, z_down = (log_r - b) / se, (log_r + b) / se
    sf = (lambda z: D.t_sf(z, dof)) if dof and math.isfinite(dof) else D.norm_sf
    return float(min(1.0, 2.0 * min(sf(z_up), sf(-z_down))))


def _ratio_word(m: dict, a: float, tol: float, rejected: bool, what: str,
                more: str = "samples") -> tuple[str, tuple, float, str]:
    """(word, ci as ratios, detectable ratio, reason) of a log-ratio measure at threshold ``a``."""
    lr, se, dof = m["log"], m["se"], m.get("dof")
    q = _q(a, dof)
    ci = (math.exp(lr - q * se), math.exp(lr + q * se))
    det = math.exp(detectable_bias(se, dof, a) + math.log1p(tol))
    if rejected:
        return ("worse" if lr > 0 else "better"), ci, det, ""
    b = math.log1p(tol)
    if lr - q * se >= -b and lr + q * se <= b:
        return "same", ci, det, ""
    # the interval is wider than the tolerance: the batches that would narrow it to fit
    room = b - abs(lr)
    need = (q * se / room) ** 2 if room > 0 else math.inf
    why = (f"the {what} ratio's interval [{ci[0]:.3g}, {ci[1]:.3g}] is not within the tolerance 1 +- {tol:g}"
           + (f"; ~{need:.3g}x the {more} would narrow it" if math.isfinite(need) else ""))
    return "inconclusive", ci, det, why


def compare(base: dict, new: dict, *, alpha: float = 0.01, target: float = 0.01, variance_tolerance: float = 0.05,
            time_tolerance: float = 0.10, time: str = "unpaired", time_note: str = "") -> Comparison:
    """Compares two sets of case statistics (case name -> :func:`case_stats`; see the module).
    ``time``: "paired" (rendered interleaved), "unpaired" (judged, and flagged so), or "not
    compared" (reported only: another machine, unless asked)."""
    for name, t in (("alpha", alpha), ("target", target)):
        if not (isinstance(t, (int, float)) and 0 < t < 1):
            raise FurnaceError(f"compare: {name} must be in (0, 1), got {t!r}")
    for name, t in (("variance tolerance", variance_tolerance), ("time tolerance", time_tolerance)):
        if not (isinstance(t, (int, float)) and 0 <= t < 10):
            raise FurnaceError(f"compare: {name} must be in [0, 10), got {t!r}")
    shared = [k for k in base if k in new]
    raw = {}
    for k in shared:
        b, n = base[k], new[k]
        raw[k] = {"bias": _bias(b, n),
                  "variance": _log_ratio(n["variance"] or math.nan, n["variance_se"] or math.nan,
                                         b["variance"] or math.nan, b["variance_se"] or math.nan),
                  "time": _time(b, n, paired=time == "paired")}
    # one family: every measure that can be judged
    fam = []
    for k in shared:
        for m, x in raw[k].items():
            if "skip" in x or (m == "time" and time == "not compared"):
                continue
            if m == "bias":
                p = x["p"]
            else:
                tol = variance_tolerance if m == "variance" else time_tolerance
                p = _tol_p(x["log"], x["se"], x.get("dof"), tol)
            fam.append((k, m, p))
    reject, adj = multiple.holm([f[2] for f in fam], alpha) if fam else ([], [])
    decided = {(k, m): (p, bool(rj), float(ad)) for (k, m, p), rj, ad in zip(fam, reject, adj)}
    a = alpha / max(len(fam), 1)                 # Holm's strictest threshold: every interval and promise
    cases = []
    for k in shared:
        ms = []
        for m, x in raw[k].items():
            if "skip" in x:
                ms.append(Measure(m, math.nan, (math.nan, math.nan), math.nan, word="inconclusive", reason=x["skip"]))
                continue
            p, rj, ad = decided.get((k, m), (math.nan, False, None))
            if m == "bias":
                bf = x.get("bf")
                q = _q(a, x["dof"]) if bf is None else bf_quantile(a / 2, bf)
                ci = (x["estimate"] - q * x["se"], x["estimate"] + q * x["se"])
                det = detectable_bias(x["se"], x["dof"], a, bf=bf)
                if rj:
                    # (nearer the closed form is better; a NaN error is worse, never better)
                    word = "better" if abs(x["new"]) < abs(x["base"]) else "worse"
                    why = f"the mean error moved from {x['base']:+.3g} to {x['new']:+.3g}"
                elif det <= target:
                    word, why = "same", ""
                else:
                    word = "inconclusive"
                    why = (f"could detect a difference of {det:.3g} at the Holm threshold, not the target {target:g}; "
                           f"~{(det / target) ** 2:.1f}x the samples on both sides would")
                ms.append(Measure("bias", x["estimate"], ci, p, ad, det, word, why))
                continue
            tol = variance_tolerance if m == "variance" else time_tolerance
            if m == "time" and time == "not compared":
                q = _q(a, x.get("dof"))
                ms.append(Measure("time", math.exp(x["log"]), (math.exp(x["log"] - q * x["se"]),
                                                                math.exp(x["log"] + q * x["se"])), math.nan,
                                  word="same", reason="not compared: " + time_note, judged=False))
                continue
            # what narrows the interval: a time ratio and a variance from batch means are as precise as
            # the batches are many, whatever their spp; per-sample moments gain from either
            moments = m == "variance" and base[k].get("variance_source") == new[k].get("variance_source") == "moments"
            word, ci, det, why = _ratio_word(x, a, tol, rj, m, "samples" if moments else "batches on both sides")
            ms.append(Measure(m, math.exp(x["log"]), ci, p, ad, det, word, why))
        # efficiency: 1 / (variance x time): the two log ratios' sum, their errors combined
        v, t = raw[k]["variance"], raw[k]["time"]
        if "skip" not in v and "skip" not in t:
            le, se = -(v["log"] + t["log"]), math.sqrt(v["se"] ** 2 + t["se"] ** 2)
            q = float(D.norm_isf(a / 2))
            ms.append(Measure("efficiency", math.exp(le), (math.exp(le - q * se), math.exp(le + q * se)), math.nan,
                              word="same", reason="reported, not judged (variance and time are)", judged=False))
        judged = [x.word for x in ms if x.judged]
        word = next((w for w in WORDS if w in judged), "same")
        note = ""
        if new[k].get("status") == "FAIL" and base[k].get("status") != "FAIL":
            word, note = "worse", "newly failing: the new run fails its own checks (the base did not)"
        cases.append(CaseComparison(k, word, tuple(ms), base[k], new[k], note))
    for k in base:
        if k not in new:
            cases.append(CaseComparison(k, "only in base", base=base[k], note="in the base run only"))
    for k in new:
        if k not in base:
            cases.append(CaseComparison(k, "only in new", new=new[k], note="in the new run only"))
    order = {w: i for i, w in enumerate(WORDS + ("only in base", "only in new"))}
    cases.sort(key=lambda c: order[c.word])
    out = Comparison(cases, alpha, target, variance_tolerance, time_tolerance, time, time_note)
    two_stage = sum(1 for k in shared if raw[k]["bias"].get("bf") is not None)
    if two_stage:
        out.notes.append(f"bias: {two_stage} case(s) with a side whose batch count followed its own image means' "
                         "spread (spread_batches): that side's spread is read from its batches before the rounds, and "
                         "the difference from the Behrens-Fisher distribution")
    return out


def baseline(result: dict) -> dict:
    """The baseline file of a stored result: its case statistics, settings and machine, in a stable
    order (no images; a few kB per case)."""
    stats = result.get("case_stats")
    if not stats:
        raise FurnaceError("this run has no case statistics (stored by an older furnace, or no case rendered): "
                           "run it again to make a baseline")
    return {"format": BASELINE_FORMAT, "title": result.get("title", ""), "created": result.get("created"),
            "run_id": result.get("run_id"), "settings": result.get("settings"), "machine": result.get("machine"),
            "cases": {k: stats[k] for k in sorted(stats)}}


def load_stats(doc: dict) -> tuple[dict, dict]:
    """(case statistics, context) of a baseline file, a stored result or a ``--json`` verdict."""
    fmt = str(doc.get("format", ""))
    if fmt == BASELINE_FORMAT:
        return doc["cases"], doc
    if "case_stats" in doc:
        return doc["case_stats"], doc
    raise FurnaceError("not a furnace baseline or verdict with case statistics (format "
                       f"{fmt or 'missing'}): save one with furnace baseline save RUN")


def machine_matches(a: dict | None, b: dict | None) -> bool:
    """Whether two runs' machines look the same (CPU, cores, platform)."""
    if not a or not b:
        return False
    keys = ("cpu", "cores", "platform", "processor")
    shared = [k for k in keys if k in a and k in b]
    return bool(shared) and all(a[k] == b[k] for k in shared)
