"""A verdict as data: strict JSON, JUnit XML, and the record ``furnace report`` reads.

The command line and the Python API (:mod:`furnace.api`) write the same files through these.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

__all__ = ["clean", "verdict_dict", "write_json", "write_junit", "stored_result"]


def clean(x):
    """Strict JSON: non-finite numbers become null (JSON has no NaN; a check's own non-finite
    fields are named in its ``nonfinite``)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    return x


def verdict_dict(verdict) -> dict:
    return clean({"alpha": verdict.alpha, "target_bias": verdict.target_bias, "run_id": verdict.run_id,
            "seconds": verdict.seconds, "passed": verdict.passed, "counts": verdict.counts(), "notes": verdict.notes,
            "reached": dict(zip(("target_reached", "bias_tests"), verdict.reached())), "images": verdict.images,
            "results": [{"case": r.case, "status": r.status, "adjusted_p": r.adjusted_p,
                         "diagnostics": r.diagnostics, "detectable_at_threshold": r.detectable,
                         "needs_spp": r.needs_spp, "spp": r.spp, "batches": r.batches, "reason": r.reason,
                         **r.check.to_dict()} for r in verdict.rows]})


def write_json(verdict, path, extra: dict | None = None) -> None:
    """The verdict as strict JSON, plus a command's own summary (``furnace stress``: "stress")."""
    d = verdict_dict(verdict)
    if extra:
        d.update(clean(extra))
    Path(path).write_text(json.dumps(d, indent=2, allow_nan=False))


def write_junit(verdict, path) -> None:
    n = verdict.counts()
    lines = ['<?xml version="1.0" encoding="utf-8"?>',
             f'<testsuite name="furnace" tests="{len(verdict.rows)}" failures="{n["FAIL"]}" '
             f'skipped="{n["SKIP"] + n["INCONCLUSIVE"]}" time="{verdict.seconds:.3f}">']
    for r in verdict.rows:
        c = r.check
        lines.append(f'  <testcase classname={quoteattr(r.case)} name={quoteattr(c.name)}>')
        if r.status == "FAIL":
            lines.append(f'    <failure message={quoteattr(c.message)}>'
                         f'{escape(f"p={c.p_value} adjusted={r.adjusted_p} statistic={c.statistic}")}</failure>')
        elif r.status == "SKIP":
            lines.append(f'    <skipped message={quoteattr(c.message)}/>')
        elif r.status == "INCONCLUSIVE":      # JUnit has no such status: skipped, and says why
            lines.append(f'    <skipped type="inconclusive" message={quoteattr("INCONCLUSIVE: " + r.reason)}/>')
        lines.append("  </testcase>")
    lines.append("</testsuite>")
    Path(path).write_text("\n".join(lines) + "\n")


def stored_result(verdict, settings, plan, title: str, machine: dict) -> dict:
    """What ``furnace report`` reads of a suite or validate run: the verdict, each case's scene and
    renderer, the settings, the machine."""
    cases = {c.name: {"scene": c.scene, "renderer": c.spec.text, "name": c.spec.display or c.spec.label,
                      "group": c.spec.adapter.group(c.spec)}
             for c in list(plan.cases) + [x for p in plan.pairs for x in (p.lo, p.hi)]
             + [x for ab in plan.comparisons for x in ab]}
    return {"format": "furnace-verdict/1", "command": settings.command, "title": title, "created": time.time(),
            "settings": settings.key(), "machine": machine, "cases": cases, **verdict_dict(verdict)}
