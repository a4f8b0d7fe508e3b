"""``furnace stress``: the stress families (``analytic_scenes.stress``) through the suite's own
planner and checks, then per family what the sweep did.

Every member value x renderer is one suite case (unbiasedness on the image mean, the finite
check; Holm over the whole stress run). :func:`summarise` reads the verdict back per family:
per value the status, bias with CI, per-sample variance of the tested statistic (from its
standard error: se^2 x batches x spp), non-finite count; per renderer the fitted exponent of
the variance along the sweep (least squares of log v on log parameter) and the first value at
which it failed.
"""
from __future__ import annotations

import math
import numpy as np

import analytic_scenes as A
from analytic_scenes.stress import FAMILIES

from .errors import FurnaceError
from .renderers.spec import RendererSpec
from .suite.applicability import renderer_skip
from .suite.cases import Case, Cases

__all__ = ["stress_cases", "summarise", "families"]


def families(names=None) -> list:
    if not names:
        return list(FAMILIES.values())
    out = []
    for n in names:
        if n not in FAMILIES:
            raise FurnaceError(f"unknown stress family {n!r}; families: {', '.join(FAMILIES)}")
        out.append(FAMILIES[n])
    return out


def _specs(fam, renderer: RendererSpec | None, dtypes) -> list:
    if renderer is not None:
        return [renderer]
    out = []
    for est in fam.estimators:
        for dt in dtypes:
            out.append(RendererSpec.parse(f"reference:{est}" + ("" if dt == "float64" else f"?dtype={dt}")))
    return out


NO_SAMPLER = ("the family forces our tracer's own uniforms (EstimatorConfig.force_u); this renderer has no "
              "injectable sampler")


def stress_cases(fams, renderer: RendererSpec | None = None, dtypes=("float64",)) -> Cases:
    """One case per (member value, renderer): the unbiased check (with the finite and sample-range
    rows every case has); a family that sets tracer options (``Family.options``) adds them to our
    tracer's spec and is skipped, with the reason, for any other renderer."""
    cases = []
    for f in fams:
        for v in f.values:
            for spec in _specs(f, renderer, dtypes):
                skip = ""
                if f.options is not None:
                    forced = spec.adapter.with_tracer_options(spec, f.options(v))
                    if forced is None:
                        skip = NO_SAMPLER
                    else:
                        spec = forced
                if not skip:                    # the suite's rules: not expressible, not reachable
                    skip = renderer_skip(f.member_name(v), A.get(f.member_name(v)).scene(f.size, f.size), spec)
                cases.append(Case(f.member_name(v), spec, ("unbiased",), f.size, skip=skip))
    return Cases(cases, [], [])


def _fit_exponent(xs, vs):
    ok = [(x, v) for x, v in zip(xs, vs) if x and x > 0 and v and v > 0 and math.isfinite(v)]
    if len(ok) < 3:
        return None
    lx, lv = np.log([x for x, _ in ok]), np.log([v for _, v in ok])
    return float(np.polyfit(lx, lv, 1)[0])


def _range(fin, rng) -> dict:
    """Counts and fractions of non-finite, negative and absurdly large samples (pixel values for
    an image renderer) and where the first of each was ({seed, row, col[, sample]})."""
    out = {"negative": None, "huge": None, "samples": None, "fractions": {}, "first": {}}
    if fin is not None and fin.status != "SKIP" and fin.check.extra.get("first"):
        out["first"]["nonfinite"] = fin.check.extra["first"]
    if rng is None:
        return out
    x = rng.check.extra
    out.update(negative=x["negative"], huge=x["huge"], samples=x["total"], above=x["above"])
    tot = max(1, x["total"])
    nf = int(fin.check.statistic) if fin is not None and fin.status != "SKIP" else 0
    out["fractions"] = {"nonfinite": nf / tot, "negative": x["negative"] / tot, "huge": x["huge"] / tot}
    for k in ("negative", "huge"):
        if x.get(f"first_{k}"):
            out["first"][k] = x[f"first_{k}"]
    return out


def summarise(verdict, plan: Cases, fams) -> list:
    """Per family: per (value, renderer) the verdict, and per renderer the variance exponent and
    the first failing value."""
    rows_by_case: dict = {}
    for r in verdict.rows:
        rows_by_case.setdefault(r.case, []).append(r)
    out = []
    for f in fams:
        members = []
        per: dict = {}
        for c in plan.cases:
            if not c.scene.startswith(f"stress:{f.name}@"):
                continue
            v = float(c.scene.partition("@")[2])
            rs = rows_by_case.get(c.name, [])
            im = next((r for r in rs if r.check.name == "image-mean"), None)
            fin = next((r for r in rs if r.check.name == "finite"), None)
            rng = next((r for r in rs if r.check.name == "sample-range" and r.status != "SKIP"), None)
            status = next((s for s in ("FAIL", "INCONCLUSIVE", "PASS", "SKIP") if any(r.status == s for r in rs)),
                          "SKIP")
            var = None
            if im is not None and im.status != "SKIP" and im.check.se is not None and im.spp and im.batches:
                var = float(im.check.se) ** 2 * im.batches * im.spp
            m = {"value": v, "renderer": c.spec.text, "name": c.spec.display or c.spec.label, "status": status,
                 "bias": None if im is None else im.check.bias, "ci": None if im is None else im.check.ci,
                 "variance": var, "spp": None if im is None else im.spp,
                 "batches": None if im is None else im.batches,
                 "nonfinite": None if fin is None or fin.status == "SKIP" else int(fin.check.statistic),
                 **_range(fin, rng),
                 "reason": next((r.reason or r.check.message for r in rs if r.status != "PASS"), "")}
            members.append(m)
            per.setdefault(m["name"], []).append(m)      # (the name leaves out the family's own options)
        summary = []
        for name, ms in per.items():
            fails = [m["value"] for m in ms if m["status"] == "FAIL"]
            summary.append({"renderer": ms[0]["renderer"], "name": name,
                            "variance_exponent": _fit_exponent([f.axis(m["value"]) for m in ms],
                                                               [m["variance"] for m in ms]),
                            "exponent_of": f.axis_name,
                            "first_failure": fails[0] if fails else None,
                            "nonfinite": sum(m["nonfinite"] or 0 for m in ms),
                            "negative": sum(m["negative"] or 0 for m in ms),
                            "huge": sum(m["huge"] or 0 for m in ms)})
        out.append({"family": f.name, "parameter": f.parameter, "why": f.why, "expect": f.expect,
                    "values": list(f.values), "members": members, "renderers": summary})
    return out
