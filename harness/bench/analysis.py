"""From timed renders to the bench's answers: error against time, efficiency, ranking.

Definitions (every error is relative to the closed form, over the reference's
exact pixels and non-zero channels):

* **relative RMSE** at a rung: sqrt of the mean over rounds of the image's mean
  squared relative error; its band is the t interval of that mean over rounds.
* **per-sample variance** v: the mean over pixels of Var[sample] / reference^2.
  From the renderer's per-pixel moments where it reports them; otherwise N x MSE
  at the top rung (N spp), which is the same quantity for an unbiased renderer
  and also counts a bias. One estimate per round; the interval is the t interval
  over rounds, so its width is the estimate's own scatter (its fourth moment),
  measured rather than assumed normal.
* **seconds per sample** tau: the top rung's wall time / its spp (per-call overhead
  included, amortised over the top rung's samples); median and range over rounds.
* **efficiency** 1 / (v tau), in 1/s: the inverse of the time to relative RMSE 1
  (so the time to RMSE e is 1 / (efficiency e^2)). Per round, log efficiency =
  -log v_r - log tau_r; the estimate is the geometric mean over rounds and the
  interval the t interval of the log, so it carries the variance's and the
  timing's uncertainty together. Estimators whose every per-sample variance is
  below ``EXACT`` are exact (zero variance up to rounding): infinitely efficient.
* **ranking**: per scene, every pair's log efficiency ratio, paired by round
  (renders of one round run seconds apart, so the machine's drift cancels), by a
  two-sided t test with Holm's correction over the scene's pairs at alpha.
* **error floors**: the mean bias at the top rung, by the suite's image-mean test
  over the rounds' top renders (two-sided; its spread pooled over the pixels where
  the renderer declares them independent, with Johnson's skewness correction), and
  the RMSE floor f, an error that does not fall as N^-1/2 whatever its sign
  pattern over the pixels (one-sided t over rounds that f^2 > 0). Per round f^2 is
  the top rung's mean squared relative error less its moments' variance / N where
  the renderer reports moments (unbiased for the pixels' mean squared bias), else
  solved from the top two rungs of MSE(N) = f^2 + v / N. Holm over both tests of
  every contestant of the bench.
* **time to error e**: interpolated (log-log) on the measured curve of relative
  RMSE against median wall time; past the top rung, extrapolated along N^-1/2 and
  flagged; never, where a significant floor (mean bias or RMSE floor) exceeds e.
* **time to verdict**: the wall time the suite's planner would predict for one
  case of this renderer on this scene (quick profile's batch counts, threshold
  alpha x first-look share / the case's checks) to detect a relative bias delta at
  99% power, from the measured variance of the suite's statistic and a fit of
  the measured wall time to overhead + spp x seconds per spp.
"""
from __future__ import annotations

import math

import numpy as np

import analytic_scenes as A
from estimators.theory import single_bounce

from ..batch import stack
from ..stats import checks
from ..stats.distributions import t_sf
from ..stats.multiple import holm
from ..stats.power import t_isf
from ..suite.cases import PROFILES, Case
from ..suite.plan import expected_rows, needed_spp, pilot_variance, pixel_dof
from .contestants import theory_variant

__all__ = ["summarise", "rank", "theory_checks", "EXACT", "BUDGETS", "ERRORS"]

EXACT = 1e-9
"""Per-sample relative variance below which an estimator counts as exact (rounding noise)."""

ERRORS = (0.01, 0.001)
BUDGETS = (0.01, 0.1, 1.0, 10.0)


def _t_interval(x, level: float):
    x = np.asarray(x, float)
    n = len(x)
    m = float(np.mean(x))
    if n < 2:
        return m, None, None
    h = float(t_isf((1 - level) / 2, n - 1)) * float(np.std(x, ddof=1)) / math.sqrt(n)
    return m, m - h, m + h


def _t_p(x) -> float:
    """Two-sided p of a one-sample t test of mean 0."""
    x = np.asarray(x, float)
    n = len(x)
    if n < 2:
        return 1.0
    sd = float(np.std(x, ddof=1))
    m = float(np.mean(x))
    if sd == 0:
        return 0.0 if m != 0 else 1.0
    return float(min(1.0, 2 * t_sf(abs(m) / (sd / math.sqrt(n)), n - 1)))


def _loglog(x0, y0, x1, y1, y):
    """x where the line through (x0, y0), (x1, y1) in log-log space reaches y."""
    if y1 == y0:
        return x1
    return math.exp(math.log(x0) + (math.log(y) - math.log(y0)) * (math.log(x1) - math.log(x0))
                    / (math.log(y1) - math.log(y0)))


def _time_to(curve, e, floor_bias):
    """(seconds, how) to reach relative RMSE e on curve [(seconds, rrmse)]."""
    if floor_bias is not None and abs(floor_bias) >= e:
        return None, "never: error floor"
    t0, r0 = curve[0]
    if r0 <= e:
        return t0, "at most (reached at the lowest rung)"
    for (ta, ra), (tb, rb) in zip(curve, curve[1:]):
        if rb <= e:
            return _loglog(ta, ra, tb, rb, e), "interpolated"
    tt, rt = curve[-1]
    if rt <= 0:
        return tt, "interpolated"
    return tt * (rt / e) ** 2, "extrapolated along N^-1/2"


def _at_budget(curve, budget):
    """(relative RMSE, how) at a wall-clock budget."""
    t0, r0 = curve[0]
    if budget < t0:
        return None, f"one call at the lowest rung takes {t0:.3g} s"
    for (ta, ra), (tb, rb) in zip(curve, curve[1:]):
        if ta <= budget <= tb and ra > 0 and rb > 0:
            return _loglog(ra, ta, rb, tb, budget), "interpolated"
    tt, rt = curve[-1]
    if budget <= tt:
        return rt, "interpolated"
    return rt * math.sqrt(tt / budget), "extrapolated along N^-1/2"


def _exp(x: float) -> float:
    """exp, infinite past the float range (a log efficiency whose rounds include a zero variance
    spans hundreds of nats: its interval's top is unbounded, not an error)."""
    return math.inf if x > 709.0 else math.exp(x)


def _fit_cost(spp, seconds):
    """(overhead s per call, s per spp): least squares of wall time on spp, overhead >= 0."""
    x, y = np.asarray(spp, float), np.asarray(seconds, float)
    if len(x) < 2:
        return 0.0, float(y[0] / x[0])
    b, a = np.polyfit(x, y, 1)
    if a < 0 or b <= 0:
        return 0.0, float(np.sum(x * y) / np.sum(x * x))
    return float(a), float(b)


def summarise(tr, *, alpha: float, size: int) -> dict:
    """One contestant's bench numbers (see the module)."""
    level = 1 - alpha
    pixels = size * size
    out = {"scene": tr.scene, "renderer": tr.spec.text, "name": tr.spec.display or tr.spec.label,
           "error": tr.error or None, "meta": tr.meta}
    if tr.error and not tr.seconds:
        return out
    S = np.asarray(tr.seconds, float)                 # (R, K)
    M = np.asarray(tr.mse, float)
    Bs = np.asarray(tr.bias, float)
    R = S.shape[0]
    spp = list(tr.rungs)
    rungs = []
    for k, n in enumerate(spp):
        m, lo, hi = _t_interval(M[:, k], level)
        rungs.append({"spp": n, "seconds": float(np.median(S[:, k])), "seconds_min": float(S[:, k].min()),
                      "seconds_max": float(S[:, k].max()), "rrmse": math.sqrt(max(m, 0.0)),
                      "rrmse_ci": None if lo is None else [math.sqrt(max(lo, 0.0)), math.sqrt(max(hi, 0.0))]})
    top = spp[-1]
    if all(v is not None for v in tr.moment_var):
        v_r, source = np.asarray(tr.moment_var, float), "moments"
    else:
        v_r, source = top * M[:, -1], "error (N x MSE against the closed form)"
    v, vlo, vhi = _t_interval(v_r, level)
    tau_r = S[:, -1] / top
    exact = bool(np.all(v_r < EXACT))
    out["ladder_sized"] = tr.sized_by
    out.update(rounds=R, rungs=rungs, variance={"value": v, "ci": None if vlo is None else [max(vlo, 0.0), vhi],
                                                "source": source, "exact": exact})
    out["variance_rounds"] = v_r.tolist()
    out["tau_rounds"] = tau_r.tolist()
    out["seconds_per_spp"] = {"median": float(np.median(tau_r)), "min": float(tau_r.min()), "max": float(tau_r.max())}
    out["paths_per_second"] = float(np.median(top * pixels / S[:, -1]))
    overhead, per_spp = _fit_cost(spp, np.median(S, axis=0))
    out["cost_fit"] = {"overhead_s": overhead, "seconds_per_spp": per_spp}
    if exact:
        out["efficiency"] = {"value": math.inf, "ci": None, "log_rounds": None}
    else:
        le = -np.log(np.maximum(v_r, 1e-300)) - np.log(tau_r)
        m, lo, hi = _t_interval(le, level)
        out["efficiency"] = {"value": _exp(m), "ci": None if lo is None else [_exp(lo), _exp(hi)],
                             "log_rounds": le.tolist()}
    out["bias"] = _bias_test(tr, Bs[:, -1], level, exact)
    f2, how = (_floor_moments(M[:, -1], v_r, top) if source == "moments" else None), \
        "the top rung's squared error less its moments' variance"
    if f2 is None:
        f2, how = _floor_rounds(spp, M), "the top two rungs' fit"
    if f2 is None or exact:
        out["floor"] = {"value": None, "f2": None, "ci": None, "p": 1.0, "significant": False}
    else:
        m, lo, hi = _t_interval(f2, level)
        out["floor"] = {"value": math.sqrt(max(m, 0.0)), "f2": m, "ci": [lo, hi], "p": _t_p_greater(f2),
                        "significant": False, "from": how}
    out["curve"] = [(r["seconds"], r["rrmse"]) for r in rungs]
    # theory's per-sample variance where the catalogue has it
    e = A.get(tr.scene)
    tv = theory_variant(tr.spec)
    out["theory_variance"] = None
    if tv and tr.ref is not None:
        cfg = tr.spec.config()
        img = e.variance(tv, e.scene(size, size), cfg.pixel if cfg is not None else "box")
        if img is not None:
            w = tr.ref.mask[..., None] & (tr.ref.value > 0)
            out["theory_variance"] = float(np.mean(img[w] / tr.ref.value[w] ** 2))
    out["_verdict_inputs"] = (tr, overhead, per_spp)
    return out


def _bias_test(tr, bias_rounds, level: float, exact: bool) -> dict:
    """The mean bias at the top rung: the suite's image-mean test over the rounds' top renders
    (their spread pooled over the pixels where the renderer declares them independent, with
    Johnson's skewness correction from the pixels' third cumulants), else the t test over the
    rounds' mean relative errors. An exact estimator's error is rounding, not a bias a user could
    see: not tested."""
    b, blo, bhi = _t_interval(bias_rounds, level)
    plain = {"value": b, "ci": None if blo is None else [blo, bhi], "p": 1.0 if exact else _t_p(bias_rounds),
             "significant": False, "test": "t over rounds"}
    if exact or len(tr.top) < 2 or tr.ref is None:
        return plain
    st = stack(tr.top)
    res = checks.global_mean_test(st.means, tr.ref.value, tr.ref.mask, 1 - level,
                                  independent_pixels=bool(tr.spec.independent_pixels))
    if res.skipped:             # (no exact pixel, or image means beyond float64: the rounds' errors say it)
        return plain
    return {"value": res.bias, "ci": list(res.ci), "p": float(res.p_value), "significant": False,
            "test": "image mean" + (", pooled over independent pixels" if res.assumes_independent_pixels else "")}


def _floor_moments(mse, var, n: int):
    """Per round, the squared error floor f^2 at the top rung (``n`` spp) from the renderer's
    moments: its mean squared relative error ``mse`` less the mean relative per-sample variance
    ``var`` / n (both per round, from ``measure.relative_errors``), i.e. the mean over pixels of
    e^2 - s^2 / N, s^2 the samples' unbiased variance. e^2 - s^2 / N is the mean over pairs of
    distinct samples of the product of their errors, so E f^2 = the mean squared bias of the pixels
    exactly, 0 for an unbiased estimator whatever the sign pattern of a bias; and a rare large
    sample enters e^2 and s^2 / N alike, so it nearly cancels (the two-rung fit's squared errors
    carry it whole)."""
    return np.asarray(mse, float) - np.asarray(var, float) / n


def _floor_rounds(spp, M):
    """Per round, the squared error floor f^2 of the model MSE(N) = f^2 + v / N, solved from the
    top two rungs N1 < N2: f^2 = (N2 MSE2 - N1 MSE1) / (N2 - N1). An unbiased estimator with
    finite variance has E f^2 = 0; a bias of any sign pattern over the pixels, or an error that
    does not fall with N, makes it positive. Only the top two rungs: the lower ones under-sample
    a heavy tail, and a fit over every rung took the top rung's tail for a floor (Mitsuba on the
    dielectric furnace: RMSE 4e-4, 3e-4, 4e-4 at 4, 16, 64 spp, then 2.9e-4 and 1.4e-4 at 256
    and 1024, which fall as N^-1/2). None with fewer than 2 rungs."""
    if len(spp) < 2:
        return None
    n1, n2 = float(spp[-2]), float(spp[-1])
    M = np.asarray(M, float)
    return (n2 * M[:, -1] - n1 * M[:, -2]) / (n2 - n1)


def _t_p_greater(x) -> float:
    """One-sided p of a t test of mean > 0."""
    x = np.asarray(x, float)
    n = len(x)
    sd = float(np.std(x, ddof=1)) if n > 1 else 0.0
    m = float(np.mean(x))
    if n < 2 or sd == 0:
        return 0.0 if m > 0 and n >= 2 else 1.0
    return float(t_sf(m / (sd / math.sqrt(n)), n - 1))


def finish(rows, *, alpha: float, errors=ERRORS, budgets=BUDGETS) -> None:
    """The error-floor tests (the mean bias, two-sided; the RMSE floor of the convergence fit,
    one-sided), Holm over both for the whole bench; then time to error, RMSE at budgets and
    time to verdict, in place."""
    live = [r for r in rows if "bias" in r]
    tests = [(r, "bias") for r in live] + [(r, "floor") for r in live]
    ps = [r[k]["p"] for r, k in tests]
    if ps:
        rej = holm(ps, alpha)[0]
        for (r, k), sig in zip(tests, rej):
            r[k]["significant"] = bool(sig)
    for r in live:
        bias = r["bias"]["value"] if r["bias"]["significant"] else None
        rfloor = r["floor"]["value"] if r["floor"]["significant"] else None
        r["bias_floor"] = bias
        r["rmse_floor"] = rfloor
        floor = max((abs(x) for x in (bias, rfloor) if x is not None), default=None)
        curve = r.pop("curve")
        r["time_to_error"] = {}
        for e in errors:
            if r["variance"]["exact"] and floor is None:
                sec, how = curve[0][0], "exact: any sample count"
            else:
                sec, how = _time_to(curve, e, floor)
            r["time_to_error"][f"{e:g}"] = {"seconds": sec, "how": how}
        r["rrmse_at_budget"] = {}
        for b in budgets:
            val, how = _at_budget(curve, b)
            r["rrmse_at_budget"][f"{b:g}"] = {"rrmse": val, "how": how}
        tr, overhead, per_spp = r.pop("_verdict_inputs")
        r["time_to_verdict"] = _time_to_verdict(tr, overhead, per_spp, alpha, errors, r["variance"]["exact"])
    for r in rows:
        r.pop("_verdict_inputs", None)
        r.pop("curve", None)


def _time_to_verdict(tr, overhead, per_spp, alpha, deltas, exact) -> dict:
    out = {}
    if len(tr.top) < 2 or tr.ref is None:
        return {f"{d:g}": None for d in deltas}
    if exact:
        return {f"{d:g}": {"seconds": None, "how": "exact: judged by the zero-variance check"} for d in deltas}
    pil = stack(tr.top)
    # (as the suite's plan reads it: each pixel's spread where an images-only renderer declares them
    # independent, else the image means' median, its precision rounds catching a shortfall)
    var = pilot_variance(pil, tr.ref, tr.spec.independent_pixels)
    # (the suite's bias test pools its spread over independent pixels: its dof per batch)
    per_batch = pixel_dof(pil, tr.ref) if tr.spec.independent_pixels else 1.0
    checks = tr.spec.adapter.default_checks(tr.scene, tr.spec)
    m = expected_rows([Case(tr.scene, tr.spec, checks)], (), ())
    a = alpha / m
    prof = PROFILES["quick"]
    for d in deltas:
        best = None
        for B in prof.choices(tr.spec):
            n = max(1, int(math.ceil(needed_spp(var, B, a, d, per_batch=per_batch))))
            sec = B * (overhead + n * per_spp)
            if best is None or sec < best["seconds"]:
                best = {"seconds": sec, "batches": B, "spp": n, "how": "predicted by the suite's plan"}
        out[f"{d:g}"] = best
    return out


def rank(rows, *, alpha: float) -> dict:
    """Ranking of one scene's contestants by efficiency, with each pair's paired test."""
    live = [r for r in rows if r.get("efficiency") and r.get("rounds", 0) >= 2]
    live.sort(key=lambda r: -r["efficiency"]["value"])
    pairs, ps = [], []
    for i, a in enumerate(live):
        for b in live[i + 1:]:
            ea, eb = a["efficiency"], b["efficiency"]
            if math.isinf(ea["value"]) or math.isinf(eb["value"]):
                both = math.isinf(ea["value"]) and math.isinf(eb["value"])
                p, ratio, ci = (1.0 if both else 0.0), (1.0 if both else math.inf), None
            else:
                n = min(len(ea["log_rounds"]), len(eb["log_rounds"]))
                d = np.asarray(ea["log_rounds"][:n]) - np.asarray(eb["log_rounds"][:n])
                m, lo, hi = _t_interval(d, 1 - alpha)
                p, ratio, ci = _t_p(d), _exp(m), (None if lo is None else [_exp(lo), _exp(hi)])
            pairs.append({"better": a["name"], "worse": b["name"], "ratio": ratio, "ci": ci, "p": p})
            ps.append(p)
    if ps:
        rej = holm(ps, alpha)
        rej = rej[0] if isinstance(rej, tuple) else rej
        for pr, sig in zip(pairs, rej):
            pr["significant"] = bool(sig)
    order = [r["name"] for r in live]
    steps = []
    for a, b in zip(order, order[1:]):
        pr = next(p for p in pairs if p["better"] == a and p["worse"] == b)
        steps.append(">" if pr["significant"] else "~")
    text = order[0] if order else ""
    for s, n in zip(steps, order[1:]):
        text += f" {s} {n}"
    return {"order": order, "steps": steps, "text": text, "pairs": pairs}


def _paired_log_ratio(a, b):
    n = min(len(a["variance_rounds"]), len(b["variance_rounds"]))
    return np.log(np.maximum(a["variance_rounds"][:n], 1e-300)) - np.log(np.maximum(b["variance_rounds"][:n], 1e-300))


def _sign_test(d, a: float) -> str:
    """'agrees' if the mean of d is shown < 0, 'contradicts' if shown > 0 (each one-sided at a)."""
    m, lo, hi = _t_interval(d, 1 - 2 * a)
    return "agrees" if hi is not None and hi < 0 else "contradicts" if lo is not None and lo > 0 else "undecided"


def theory_checks(rows, *, alpha: float) -> list:
    """Where theory orders the estimators' per-sample variances, or gives them in closed form,
    whether the measurement agrees: 'agrees' (shown in the predicted direction, or the closed
    form inside the interval), 'contradicts' (shown the other way, or outside), 'undecided'.
    Bonferroni over the bench's claims: a correct tracer contradicts none of them with
    probability at least 1 - alpha."""
    by = {(r["scene"], r["renderer"]): r for r in rows if "variance" in r}
    claims = []                                  # (scene, claim, why, values, test: level a -> result)

    def get(scene, v):
        return by.get((scene, f"reference:{v}"))

    def ordered(scene, better, worse, why):
        a, b = get(scene, better), get(scene, worse)
        if a is None or b is None:
            return
        va, vb = a["variance"], b["variance"]
        if va["exact"] or vb["exact"]:
            fixed = "undecided" if va["exact"] and vb["exact"] else "agrees" if va["exact"] else "contradicts"
            test = (lambda f: lambda level: f)(fixed)
        else:
            test = (lambda d: lambda level: _sign_test(d, level))(_paired_log_ratio(a, b))   # theory: d < 0
        claims.append((scene, f"variance {better} < {worse}", why, [va["value"], vb["value"]], test))

    for s in sorted({r["scene"] for r in rows}):
        e = A.get(s)
        if "furnace" in e.tags and "lambertian" in e.tags:
            ordered(s, "brdf", "uniform", "cosine sampling matches fr cos on a diffuse surface under uniform light")
        if "direct" in e.tags and "area-light" in e.tags:
            ordered(s, "light", "brdf", "a small light: sampling it beats finding it by BSDF samples")
        bal, li, br = get(s, "mis-balance"), get(s, "light"), get(s, "brdf")
        if single_bounce(e.scene()) and bal and li and br:
            best = min((li, br), key=lambda r: r["variance"]["value"])
            n = min(len(bal["variance_rounds"]), len(best["variance_rounds"]))
            d = np.asarray(bal["variance_rounds"][:n]) - np.asarray(best["variance_rounds"][:n]) - 0.5
            claims.append((s, f"variance mis-balance <= {best['name']} + 1/2 (Veach's bound)",
                           "balance heuristic, one sample per technique: V <= V_best + (1 - 1/2) mu^2",
                           [bal["variance"]["value"], best["variance"]["value"] + 0.5],
                           (lambda d: lambda level: _sign_test(d, level))(d)))
    for r in rows:
        tv = r.get("theory_variance")
        if tv is None or "variance_rounds" not in r:
            continue

        def closed(level, v=np.asarray(r["variance_rounds"], float), tv=tv):
            m, lo, hi = _t_interval(v, 1 - level)
            return "undecided" if lo is None else ("agrees" if lo <= tv <= hi else "contradicts")
        claims.append((r["scene"], f"{r['name']}: per-sample variance = closed form {tv:.4g}",
                       "the catalogue's closed-form variance", [r["variance"]["value"], tv], closed))
    a = alpha / max(len(claims), 1)
    return [{"scene": sc, "claim": cl, "why": why, "values": vals, "result": test(a), "level": a}
            for sc, cl, why, vals, test in claims]
