"""Verdict outputs: the console verdict; JSON and JUnit XML (written by
:mod:`reports.record`, re-exported here)."""
from __future__ import annotations

import math

from .record import clean, verdict_dict, write_json, write_junit

__all__ = ["fmt_number", "case_summaries", "print_verdict", "summary_line", "plan_lines", "clean", "verdict_dict", "write_json",
           "write_junit"]


def fmt_number(x, spec=".3g") -> str:
    """A number formatted; '' for None; a non-finite one or a stored string (JSON keeps NaN as
    null, older results as "nan") as its text."""
    if x is None:
        return ""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    return format(v, spec) if math.isfinite(v) else str(x)




STYLE = {"PASS": "[green]PASS[/]", "FAIL": "[bold red]FAIL[/]", "INCONCLUSIVE": "[bold yellow]INCONCLUSIVE[/]",
         "SKIP": "[yellow]SKIP[/]"}
WORST = ("FAIL", "INCONCLUSIVE", "PASS", "SKIP")


def _row_text(r) -> str:
    """One row as text: the check, p, bias with CI, detectable bias and, for a row that did not
    pass, why."""
    c = r.check
    if r.status == "SKIP":
        return f"{c.name}: {c.message.removeprefix('skipped: ')}"
    p = r.adjusted_p if r.adjusted_p is not None else c.p_value
    parts = [f"{c.name}: statistic {fmt_number(c.statistic)}", f"p (Holm) {fmt_number(p, '.2g')}"]
    if c.bias is not None:
        bias = f"bias {fmt_number(c.bias, '+.2e')}"
        if c.ci:
            bias += f" [{fmt_number(c.ci[0], '+.1e')}, {fmt_number(c.ci[1], '+.1e')}]"
        if c.tolerance:
            bias += f" tol {c.tolerance:g}"
        parts.append(bias)
    det = r.detectable if r.detectable is not None else c.detectable_bias
    if det is not None:
        parts.append(f"detectable {fmt_number(det, '.2e')}")
    msg = c.message if r.status == "FAIL" else ""
    if r.status == "INCONCLUSIVE":
        msg = r.reason + (f"; needs ~{r.needs_spp} spp x {r.batches} batches" if r.needs_spp else "")
    if r.diagnostics:
        msg += f" (z-map: {r.diagnostics})"
    return ", ".join(parts) + (f"; {msg}" if msg else "")


def _line(con, status: str, case: str, text: str, cols: int) -> None:
    """``STATUS  case  text``: the status and the whole case name first, on one line (``grep``
    finds the case with its status); the text wraps at word boundaries, indented."""
    import textwrap
    from rich.markup import escape as esc
    head = f"{status:<12} {case}"
    body = textwrap.wrap(text, width=max(cols - 6, 30), break_long_words=False, break_on_hyphens=False)
    first, rest = (body[0], body[1:]) if body else ("", [])
    if len(head) + 2 + len(first) > cols:
        rest, first = [first] + rest, ""
    styled = STYLE[status] + " " * (12 - len(status)) + " " + esc(case)
    con.print(styled + (f"  {esc(first)}" if first else ""), soft_wrap=True, highlight=False)
    for ln in rest:
        con.print("      " + esc(ln), soft_wrap=True, highlight=False)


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
    """One line per case (its worst status, checks passed, worst p, largest detectable bias),
    then every row that did not pass in full; ``verbose``: every row in full. Lines, not a
    table: a case name is never split, whatever the width ($COLUMNS when piped)."""
    from reports.console import console, width
    import shutil
    con = console()
    cols = width() or shutil.get_terminal_size((100, 24)).columns
    from rich.markup import escape as esc
    con.print(f"[bold]{esc(title)}[/]: Holm-Bonferroni over the suite at alpha = {verdict.alpha:g}", highlight=False)
    ladders: dict = {}
    for r in verdict.rows:
        if r.status != "SKIP" and r.check.extra.get("verdict"):
            ladders.setdefault(r.case, []).append(r)
    for case, status, ok, n, skipped, p, det in case_summaries(verdict):
        text = f"{ok}/{n} checks passed" + (f", {skipped} skipped" if skipped else "")
        if p is not None:
            text += f"; worst p (Holm) {fmt_number(p, '.2g')}"
        if det is not None:
            text += f"; detectable bias {fmt_number(det, '.2e')}"
        for r in ladders.get(case, []):
            text += "; " + ladder_text(r)
        _line(con, status, case, text, cols)
    shown = verdict.rows if verbose else [r for r in verdict.rows if r.status != "PASS"]
    if shown:
        con.print(f"[bold]{'every row' if verbose else 'rows that did not pass'}[/] ({len(shown)}"
                  + ("" if verbose else "; --verbose prints every row") + "):", highlight=False)
        for r in shown:
            _line(con, r.status, r.case, _row_text(r), cols)
    for note in verdict.notes:
        con.print(f"note: {esc(note)}", highlight=False)
    con.print(esc(summary_line(verdict)), highlight=False)


def ladder_text(r) -> str:
    """A consistency row in a few words: its verdict, the rate with its range, the limit and the N
    from which the bias stays within the target."""
    x = r.check.extra
    word = x["verdict"]
    if word == "UNBIASED":
        return "UNBIASED at every rung"
    lo, hi = x["rate_range"]
    text = f"{word}: limit {fmt_number(r.check.bias, '+.2g')}"
    if word in ("CONSISTENT", "INCONCLUSIVE"):
        text += f", bias ~ N^-{fmt_number(x['rate'], '.2f')} (rate {fmt_number(lo, '.2f')} to {fmt_number(hi, '.2f')})"
    n = x.get("n_below_target")
    if word == "CONSISTENT" and n is not None and math.isfinite(n):
        text += f", within the target from N ~ {n:.3g} spp"
    return text


def summary_line(verdict) -> str:
    """What the run achieved: counts, and in how many bias tests the target was reached."""
    n = verdict.counts()
    reached, bias = verdict.reached()
    if not verdict.verified:
        return (f"nothing was verified: all {n['SKIP']} checks were skipped (run {verdict.run_id}; exit 3); "
                "see each row's reason")
    out = getattr(verdict, "budget", None) and verdict.budget.get("left_out")
    left = f"; {len(out)} case(s) left out by --budget, not verified (exit 3)" if out else ""
    return (f"{n['PASS']} passed, {n['FAIL']} failed, {n['INCONCLUSIVE']} inconclusive, {n['SKIP']} skipped in "
            f"{verdict.seconds:.1f} s (run {verdict.run_id}); detectable bias <= {verdict.target_bias:g} (relative, "
            f"99% power, Holm threshold) in {reached} of {bias} bias tests{left}")


def budget_lines(budget: dict | None) -> list:
    """What ``--budget`` chose (see :meth:`harness.suite.run._Run.fit_budget`): the cases it
    verifies at the target, the ones left out whole and what each would need."""
    if not budget:
        return []
    v, out_ = budget["verified"], budget["left_out"]
    lines = [f"--budget {budget['seconds']:g} s: verifies {len(v)} of {len(v) + len(out_)} planned cases at the target "
             f"(predicted {budget['predicted_seconds']:.3g} s on {budget['workers']} process(es) after "
             f"{budget['spent_seconds']:.3g} s of references and pilots; the harness's own "
             f"{1e3 * budget['overhead_per_batch']:.2g} ms a batch counted)"]
    if out_:
        secs = [o["predicted_seconds"] for o in out_.values()]
        more = "an unknown time" if any(s is None for s in secs) else f"~{sum(secs):.3g} s"
        lines.append(f"--budget: {len(out_)} case(s) left out whole (never given fewer samples), each a SKIP row; "
                     f"they would need {more} more:")
        for name, o in sorted(out_.items(), key=lambda kv: -(kv[1]["predicted_seconds"] or math.inf)):
            sec = "time unknown" if o["predicted_seconds"] is None else f"~{o['predicted_seconds']:.3g} s"
            lines.append(f"  left out: {name}: {o['batches']} x {o['spp']} spp (set by {o['set_by']}), {sec}")
    return lines


def means_plan_most(p: dict) -> int | None:
    """For an undeclared images-only plan (JSON), whose precision rounds may go beyond
    EXTEND_MAX x its batches (to the bound plan's samples): its most batches; else None."""
    from harness.suite.plan import EXTEND_MAX
    most = p.get("most_batches", 0)
    return most if most > EXTEND_MAX * p["batches"] else None


def means_plan_words(p: dict) -> str:
    """How an undeclared images-only plan (JSON) read its pilot: "from each pixel's spread, guarded
    by the image means; its batches for their spread's 3% lower quantile"
    (:attr:`Plan.first_stage_quantile`); a result written before that rule (its ``means_quantile``,
    the chi2 quantile its image means were read at): "at the pilot's median" or "low, at an 85%
    lower confidence bound of the pilot's variance"."""
    f = p.get("first_stage_quantile")
    if f is not None:
        return f"from each pixel's spread, guarded by the image means; its batches for their spread's {f:.0%} lower quantile"
    q = p.get("means_quantile")
    if q is None or q <= 0.5:
        return "at the pilot's median"
    return f"low, at an {q:.0%} lower confidence bound of the pilot's variance"


def plan_lines(plan: dict, *, title: str) -> list:
    """The lines of ``--plan`` (see :func:`harness.suite.plan_suite`): per case batches x spp, what
    set the spp, the predicted seconds and the plan's samples over the information limit n*; the
    total, the skipped cases, the notes."""
    ps = plan["plans"]
    out = [f"{title} --plan: {len(ps)} cases planned at Holm's strictest threshold {plan['threshold']:.2g}, "
           "before any main batch renders (where a renderer's pixels are independent the first look re-plans each "
           "batch count from its first batches' moments, or without moments from their pixels' spread, and a case "
           "whose final spread is wider than planned renders more)"]
    w = max([len(k) for k in ps] + [4])
    out.append(f"{'case':{w}s}  {'batches x spp':>15s}  {'set by':22s}  {'predicted':>10s}  {'samples / n*':>12s}")
    total = 0.0
    for name, p in ps.items():
        sec = p.get("predicted_seconds")
        total += sec or 0.0
        q = p.get("planned_over_limit")
        over = "-" if q is None else f"{q:.3g}x"
        pred = "?" if sec is None else f"{sec:.3g}s"
        out.append(f"{name:{w}s}  {p['batches']:>5d} x {p['spp']:<7d}  {p['set_by']:22s}  {pred:>10s}  {over:>12s}")
    said = f"{total:.0f}" if total >= 10 else f"{total:.2g}"     # (a plan of a few tenths of a second is not "0 s")
    out.append(f"total: {sum(p['batches'] * p['spp'] for p in ps.values())} batch-spp over {len(ps)} cases, predicted "
               f"{said} s of rendering in one process (ours: one batch timed at each case's planned spp; "
               "other renderers: their pilot and timing batches, the last two at half the plan's spp where that is "
               "far above the first's)")
    from harness.suite.plan import EXTEND_MAX, PIXEL_FLOOR_MAX
    for name, p in ps.items():
        if means_plan_most(p):
            expect = p.get("expected_batches")
            out.append(f"{name}: images only, pixels not declared independent: planned {means_plan_words(p)}"
                       + (f" (Stein's round is expected to take it to {expect} batches, which its predicted seconds "
                          "count)" if expect else "")
                       + f"; a final spread wider than planned may take it to {p['most_batches']} batches "
                       f"({EXTEND_MAX}x the samples the image means' 90% upper bound would plan)")
    for name, p in ps.items():
        if p.get("pixel_tests_would_need_spp"):
            out.append(f"per-pixel tests skipped: {name}: near-normal pixel means would need "
                       f"{p['pixel_tests_would_need_spp']} spp per batch (over {PIXEL_FLOOR_MAX}x the case's other need)")
    for name, why in plan.get("skips", {}).items():
        out.append(f"skipped: {name}: {why}")
    out += budget_lines(plan.get("budget"))
    for note in plan.get("notes", []):
        out.append(f"note: {note}")
    out.append("samples / n*: the plan's samples over the fewest a z test with known variance would need for the "
               "image-mean promise (\"-\": the pilot saw no variance in the image mean, so n* = 0; below 1x for an "
               "undeclared images-only case, whose planned batches its round completes)")
    return out
