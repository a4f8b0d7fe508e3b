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

from analytic_scenes.stress import FAMILIES

from .errors import FurnaceError
from .spec import RendererSpec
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


def stress_cases(fams, renderer: RendererSpec | None = None, dtypes=("float64",)) -> Cases:
    cases = []
    for f in fams:
        for v in f.values:
            for spec in _specs(f, renderer, dtypes):
                cases.append(Case(f.member_name(v), spec, ("unbiased",), f.size))
    return Cases(cases, [], [])


def _fit_exponent(xs, vs):
    ok = [(x, v) for x, v in zip(xs, vs) if x and x > 0 and v and v > 0 and math.isfinite(v)]
    if len(ok) < 3:
        return None
    lx, lv = np.log([x for x, _ in ok]), np.log([v for _, v in ok])
    return float(np.polyfit(lx, lv, 1)[0])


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
                 "reason": next((r.reason or r.check.message for r in rs if r.status != "PASS"), "")}
            members.append(m)
            per.setdefault(m["renderer"], []).append(m)
        summary = []
        for spec_text, ms in per.items():
            fails = [m["value"] for m in ms if m["status"] == "FAIL"]
            summary.append({"renderer": spec_text, "name": ms[0]["name"],
                            "variance_exponent": _fit_exponent([f.axis(m["value"]) for m in ms],
                                                               [m["variance"] for m in ms]),
                            "exponent_of": f.axis_name,
                            "first_failure": fails[0] if fails else None,
                            "nonfinite": sum(m["nonfinite"] or 0 for m in ms)})
        out.append({"family": f.name, "parameter": f.parameter, "why": f.why, "expect": f.expect,
                    "values": list(f.values), "members": members, "renderers": summary})
    return out
