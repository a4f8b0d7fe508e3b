"""A comparison of two runs as people read it: the console, Markdown for CI summaries, JUnit
rows per case, the JSON record and the report's section."""
from __future__ import annotations

import math
import time
from xml.sax.saxutils import quoteattr

from .record import clean, xml_text
from .verdict import fmt_number

__all__ = ["print_comparison", "markdown_text", "junit_text", "comparison_dict", "measure_text", "COMPARE_FORMAT"]

COMPARE_FORMAT = "furnace-compare/1"
STYLE = {"worse": "[bold red]worse[/]", "better": "[green]better[/]", "same": "[green]same[/]",
         "inconclusive": "[bold yellow]inconclusive[/]", "only in base": "[yellow]only in base[/]",
         "only in new": "[yellow]only in new[/]"}


def measure_text(m) -> str:
    """One measure in a few words: "variance x1.102 [1.081, 1.124] worse"."""
    if not m.judged and m.name == "efficiency":
        return f"efficiency x{fmt_number(m.estimate, '.3g')} [{fmt_number(m.ci[0], '.3g')}, {fmt_number(m.ci[1], '.3g')}]"
    if m.name == "bias":
        head = f"bias {fmt_number(m.estimate, '+.2e')} [{fmt_number(m.ci[0], '+.1e')}, {fmt_number(m.ci[1], '+.1e')}]"
    else:
        head = f"{m.name} x{fmt_number(m.estimate, '.3g')} [{fmt_number(m.ci[0], '.3g')}, {fmt_number(m.ci[1], '.3g')}]"
    word = m.word if m.judged else "not judged"
    return f"{head} {word}" + (f" ({m.reason})" if m.reason and m.word != "same" else "")


def _lines(cmp) -> list:
    out = []
    for c in cmp.cases:
        if not c.measures:
            out.append((c.word, c.case, c.note))
            continue
        text = "; ".join(measure_text(m) for m in c.measures)
        out.append((c.word, c.case, (c.note + "; " if c.note else "") + text))
    return out


def print_comparison(cmp) -> None:
    from rich.markup import escape as esc
    from reports.console import console
    con = console()
    con.print(f"[bold]furnace compare[/]: Holm over {sum(1 for c in cmp.cases for m in c.measures if m.judged)} "
              f"measures at alpha = {cmp.alpha:g}; bias target {cmp.target:g}, variance tolerance "
              f"{cmp.variance_tolerance:g}, time tolerance {cmp.time_tolerance:g}", highlight=False)
    for word, case, text in _lines(cmp):
        con.print(f"{STYLE[word]:<14} {esc(case)}  {esc(text)}", highlight=False, soft_wrap=True)
    con.print(f"time per sample: {cmp.time}" + (f" ({esc(cmp.time_note)})" if cmp.time_note else ""), highlight=False)
    for n in cmp.notes:
        con.print(f"note: {esc(n)}", highlight=False)
    n = cmp.counts()
    con.print(", ".join(f"{v} {k}" for k, v in n.items() if v) or "no cases", highlight=False)


def markdown_text(cmp) -> str:
    """The comparison as GitHub-flavoured Markdown, worse cases first."""
    n = cmp.counts()
    head = ("FAIL: something got worse" if n["worse"] else "inconclusive" if n["inconclusive"] else
            "nothing got worse")
    out = [f"## furnace compare: {head}", "",
           ", ".join(f"**{v}** {k}" for k, v in n.items() if v), "",
           f"Holm at alpha = {cmp.alpha:g} over every judged measure; bias target {cmp.target:g}, variance "
           f"tolerance {cmp.variance_tolerance:g}, time tolerance {cmp.time_tolerance:g}; time per sample: "
           f"{cmp.time}" + (f" ({cmp.time_note})" if cmp.time_note else "") + ".", "",
           "| case | verdict | bias difference [CI] | variance ratio [CI] | time ratio [CI] | efficiency ratio [CI] |",
           "|---|---|---|---|---|---|"]
    for c in cmp.cases:
        by = {m.name: m for m in c.measures}

        def cell(name):
            m = by.get(name)
            if m is None or not math.isfinite(m.estimate):
                return "-" if m is None else (m.reason or "-")
            fmt = "+.2e" if name == "bias" else ".3g"
            x = f"{fmt_number(m.estimate, fmt)} [{fmt_number(m.ci[0], fmt)}, {fmt_number(m.ci[1], fmt)}]"
            if name != "efficiency":
                x += f" {m.word if m.judged else 'not judged'}"
            return x
        word = f"**{c.word}**" if c.word == "worse" else c.word
        if c.note:
            word += f" ({c.note})"
        out.append(f"| {c.case.replace('|', '/')} | {word} | {cell('bias')} | {cell('variance')} | {cell('time')} | "
                   f"{cell('efficiency')} |")
    out += ["", *[f"- {n}" for n in cmp.notes], ""]
    return "\n".join(out)


def junit_text(cmp) -> str:
    """A JUnit row per case: worse is a failure, inconclusive and one-sided cases are skipped."""
    n = cmp.counts()
    lines = ['<?xml version="1.0" encoding="utf-8"?>',
             f'<testsuite name="furnace-compare" tests="{len(cmp.cases)}" failures="{n["worse"]}" '
             f'skipped="{n["inconclusive"] + n["only in base"] + n["only in new"]}">']
    for word, case, text in _lines(cmp):
        lines.append(f"  <testcase classname=\"furnace-compare\" name={quoteattr(xml_text(case))}>")
        if word == "worse":
            lines.append(f"    <failure message={quoteattr(xml_text(text))}/>")
        elif word in ("inconclusive", "only in base", "only in new"):
            lines.append(f"    <skipped message={quoteattr(xml_text(word + ': ' + text))}/>")
        lines.append("  </testcase>")
    lines.append("</testsuite>")
    return "\n".join(lines) + "\n"


def comparison_dict(cmp, base_doc: dict | None = None, new_doc: dict | None = None) -> dict:
    """The comparison as strict JSON (what ``furnace report`` reads: format furnace-compare/1)."""
    def side_images(doc):
        return (doc or {}).get("images", {}) if isinstance(doc, dict) else {}
    cases = []
    for c in cmp.cases:
        cases.append({"case": c.case, "verdict": c.word, "note": c.note,
                      "measures": [{"name": m.name, "estimate": m.estimate, "ci": list(m.ci), "p_value": m.p_value,
                                    "adjusted_p": m.adjusted_p, "detectable": m.detectable, "verdict": m.word,
                                    "judged": m.judged, "reason": m.reason} for m in c.measures],
                      "base": {k: v for k, v in (c.base or {}).items() if k not in ("errors", "seconds")} or None,
                      "new": {k: v for k, v in (c.new or {}).items() if k not in ("errors", "seconds")} or None})
    return clean({"format": COMPARE_FORMAT, "created": time.time(), "alpha": cmp.alpha, "target": cmp.target,
                  "variance_tolerance": cmp.variance_tolerance, "time_tolerance": cmp.time_tolerance,
                  "time": cmp.time, "time_note": cmp.time_note, "counts": cmp.counts(), "exit_code": cmp.exit_code,
                  "notes": cmp.notes, "cases": cases,
                  "images": {"base": side_images(base_doc), "new": side_images(new_doc)},
                  "sources": {"base": (base_doc or {}).get("source"), "new": (new_doc or {}).get("source")}})
