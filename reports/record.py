"""A verdict as data: strict JSON, JUnit XML, and the record ``furnace report`` reads.

The command line and the Python API (:mod:`furnace.api`) write the same files through these.
"""
from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

__all__ = ["clean", "verdict_dict", "write_json", "write_junit", "stored_result", "xml_text"]

_ANSI = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b\][^\x07\x1b]*(?:\x07|\x1b\\)|\x1b[@-Z\\-_]")
"""Terminal escape sequences (colours, cursor moves, titles) a renderer's log may carry."""
_NOT_XML = re.compile("[^\x09\x0a\x0d\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
"""Characters XML 1.0 forbids (NUL and the other C0 controls, lone surrogates, U+FFFE, U+FFFF)."""


def xml_text(x) -> str:
    """Text that XML 1.0 can carry: terminal escape sequences removed, every other character XML
    forbids replaced by U+FFFD (so that a renderer's coloured stderr or a name with control
    characters cannot make a JUnit file that CI refuses)."""
    return _NOT_XML.sub("\ufffd", _ANSI.sub("", str(x)))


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
                         **({"samples_over_limit": r.over_limit, "threshold": r.threshold}
                            if getattr(r, "over_limit", None) is not None else {}),
                         **r.check.to_dict()} for r in verdict.rows],
            **({"case_stats": verdict.stats} if getattr(verdict, "stats", None) else {}),
            **({"plans": verdict.plans} if getattr(verdict, "plans", None) else {}),
            **({"budget": verdict.budget} if getattr(verdict, "budget", None) else {})})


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
    def attr(x):
        return quoteattr(xml_text(x))
    for r in verdict.rows:
        c = r.check
        lines.append(f'  <testcase classname={attr(r.case)} name={attr(c.name)}>')
        if r.status == "FAIL":
            lines.append(f'    <failure message={attr(c.message)}>'
                         f'{escape(xml_text(f"p={c.p_value} adjusted={r.adjusted_p} statistic={c.statistic}"))}</failure>')
        elif r.status == "SKIP":
            lines.append(f'    <skipped message={attr(c.message)}/>')
        elif r.status == "INCONCLUSIVE":      # JUnit has no such status: skipped, and says why
            lines.append(f'    <skipped type="inconclusive" message={attr("INCONCLUSIVE: " + r.reason)}/>')
        lines.append("  </testcase>")
    lines.append("</testsuite>")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def stored_result(verdict, settings, plan, title: str, machine: dict) -> dict:
    """What ``furnace report`` reads of a suite or validate run: the verdict, each case's scene and
    renderer, the settings, the machine."""
    cases = {c.name: {"scene": c.scene, "renderer": c.spec.text, "name": c.spec.display or c.spec.label,
                      "group": c.spec.adapter.group(c.spec)}
             for c in list(plan.cases) + [x for p in plan.pairs for x in (p.lo, p.hi)]
             + [x for ab in plan.comparisons for x in ab]}
    return {"format": "furnace-verdict/1", "command": settings.command, "title": title, "created": time.time(),
            "settings": settings.key(), "machine": machine, "cases": cases, **verdict_dict(verdict)}
