"""Verdict outputs: console table, JSON, JUnit XML."""
from __future__ import annotations

import json
import math
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr


def _fmt(x, spec=".3g"):
    if x is None:
        return ""
    try:
        if not math.isfinite(x):
            return str(x)
    except TypeError:
        return str(x)
    return format(x, spec)


def print_verdict(verdict, *, title: str = "furnace suite") -> None:
    from rich.table import Table
    from reports.console import console
    t = Table(title=f"{title}: Holm-Bonferroni over the suite at alpha = {verdict.alpha:g}")
    for col in ("case", "check", "statistic", "p (Holm)", "bias [CI]", "detectable", "verdict"):
        t.add_column(col, overflow="fold")
    for r in verdict.rows:
        c = r.check
        if r.status == "SKIP":
            t.add_row(r.case, c.name, "", "", "", "", f"[yellow]SKIP[/] {c.message.removeprefix('skipped: ')}")
            continue
        p = r.adjusted_p if r.adjusted_p is not None else c.p_value
        bias = ""
        if c.bias is not None:
            bias = _fmt(c.bias, "+.2e")
            if c.ci:
                bias += f" [{_fmt(c.ci[0], '+.1e')}, {_fmt(c.ci[1], '+.1e')}]"
            if c.tolerance:
                bias += f" tol {c.tolerance:g}"
        style = {"PASS": "[green]PASS[/]", "FAIL": "[bold red]FAIL[/]",
                 "INCONCLUSIVE": "[bold yellow]INCONCLUSIVE[/]"}[r.status]
        msg = c.message if r.status == "FAIL" else ""
        if r.status == "INCONCLUSIVE":
            msg = r.reason + (f"; needs ~{r.needs_spp} spp x {r.batches} batches" if r.needs_spp else "")
        if r.diagnostics:
            msg += f" (z-map: {r.diagnostics})"
        det = r.detectable if r.detectable is not None else c.detectable_bias
        t.add_row(r.case, c.name, _fmt(c.statistic), _fmt(p, ".2g"), bias, _fmt(det, ".2e"),
                  style + (f" {msg}" if msg else ""))
    con = console()
    con.print(t)
    for note in verdict.notes:
        con.print(f"note: {note}")
    con.print(summary_line(verdict))


def summary_line(verdict) -> str:
    """What the run achieved: counts, and in how many bias tests the target was reached."""
    n = verdict.counts()
    reached, bias = verdict.reached()
    return (f"{n['PASS']} passed, {n['FAIL']} failed, {n['INCONCLUSIVE']} inconclusive, {n['SKIP']} skipped in "
            f"{verdict.seconds:.1f} s (run {verdict.run_id}); detectable bias <= {verdict.target_bias:g} (relative, "
            f"99% power, Holm threshold) in {reached} of {bias} bias tests")


def verdict_dict(verdict) -> dict:
    return {"alpha": verdict.alpha, "target_bias": verdict.target_bias, "run_id": verdict.run_id,
            "seconds": verdict.seconds, "passed": verdict.passed, "counts": verdict.counts(), "notes": verdict.notes,
            "reached": dict(zip(("target_reached", "bias_tests"), verdict.reached())),
            "results": [{"case": r.case, "status": r.status, "adjusted_p": r.adjusted_p,
                         "diagnostics": r.diagnostics, "detectable_at_threshold": r.detectable,
                         "needs_spp": r.needs_spp, "spp": r.spp, "batches": r.batches, "reason": r.reason,
                         **r.check.to_dict()} for r in verdict.rows]}


def write_json(verdict, path) -> None:
    Path(path).write_text(json.dumps(verdict_dict(verdict), indent=2))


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
