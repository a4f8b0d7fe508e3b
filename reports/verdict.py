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


STYLE = {"PASS": "[green]PASS[/]", "FAIL": "[bold red]FAIL[/]", "INCONCLUSIVE": "[bold yellow]INCONCLUSIVE[/]",
         "SKIP": "[yellow]SKIP[/]"}
WORST = ("FAIL", "INCONCLUSIVE", "PASS", "SKIP")


def _rows_table(title, rows):
    """Every given row in full: case, check, statistic, p, bias with CI, detectable bias, verdict.
    The case column never wraps (``grep`` finds a case on its line); the message column folds."""
    from rich.table import Table
    t = Table(title=title)
    t.add_column("case", no_wrap=True)
    t.add_column("check", no_wrap=True)
    for col in ("statistic", "p (Holm)", "bias [CI]", "detectable"):
        t.add_column(col, overflow="fold")
    t.add_column("verdict", overflow="fold", ratio=1)
    for r in rows:
        c = r.check
        if r.status == "SKIP":
            t.add_row(r.case, c.name, "", "", "", "", f"{STYLE['SKIP']} {c.message.removeprefix('skipped: ')}")
            continue
        p = r.adjusted_p if r.adjusted_p is not None else c.p_value
        bias = ""
        if c.bias is not None:
            bias = _fmt(c.bias, "+.2e")
            if c.ci:
                bias += f" [{_fmt(c.ci[0], '+.1e')}, {_fmt(c.ci[1], '+.1e')}]"
            if c.tolerance:
                bias += f" tol {c.tolerance:g}"
        msg = c.message if r.status == "FAIL" else ""
        if r.status == "INCONCLUSIVE":
            msg = r.reason + (f"; needs ~{r.needs_spp} spp x {r.batches} batches" if r.needs_spp else "")
        if r.diagnostics:
            msg += f" (z-map: {r.diagnostics})"
        det = r.detectable if r.detectable is not None else c.detectable_bias
        t.add_row(r.case, c.name, _fmt(c.statistic), _fmt(p, ".2g"), bias, _fmt(det, ".2e"),
                  STYLE[r.status] + (f" {msg}" if msg else ""))
    return t


def case_summaries(verdict) -> list:
    """One line per case: (case, status, checks passed of judged, worst p, largest detectable bias)."""
    by: dict = {}
    for r in verdict.rows:
        by.setdefault(r.case, []).append(r)
    out = []
    for case, rs in by.items():
        status = next(s for s in WORST if any(r.status == s for r in rs))
        judged = [r for r in rs if r.status != "SKIP"]
        ps = [r.adjusted_p if r.adjusted_p is not None else r.check.p_value for r in judged]
        ps = [p for p in ps if p is not None and math.isfinite(p)]
        dets = [r.detectable if r.detectable is not None else r.check.detectable_bias for r in judged
                if r.promises_bias]
        dets = [d for d in dets if d is not None and math.isfinite(d)]
        out.append((case, status, sum(r.status == "PASS" for r in judged), len(judged), len(rs) - len(judged),
                    min(ps) if ps else None, max(dets) if dets else None))
    return out


def print_verdict(verdict, *, title: str = "furnace suite", verbose: bool = False) -> None:
    """By default one line per case, then every row that is not a PASS in full; ``verbose``:
    every row in full."""
    from rich.table import Table
    from reports.console import console
    con = console()
    head = f"{title}: Holm-Bonferroni over the suite at alpha = {verdict.alpha:g}"
    if verbose:
        con.print(_rows_table(head, verdict.rows))
    else:
        t = Table(title=head)
        t.add_column("case", no_wrap=True)
        t.add_column("verdict", no_wrap=True)
        t.add_column("checks passed", justify="right", no_wrap=True)
        t.add_column("worst p (Holm)", justify="right", no_wrap=True)
        t.add_column("detectable bias", justify="right", no_wrap=True)
        for case, status, ok, n, skipped, p, det in case_summaries(verdict):
            t.add_row(case, STYLE[status], f"{ok}/{n}" + (f" ({skipped} skipped)" if skipped else ""),
                      _fmt(p, ".2g"), _fmt(det, ".2e"))
        con.print(t)
        attention = [r for r in verdict.rows if r.status != "PASS"]
        if attention:
            con.print(_rows_table(f"rows that did not pass ({len(attention)}; --verbose prints every row)",
                                  attention))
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
            "reached": dict(zip(("target_reached", "bias_tests"), verdict.reached())), "images": verdict.images,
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
