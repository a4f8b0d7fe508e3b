"""``furnace bench`` on the console and as JSON."""
from __future__ import annotations

import json
import math
from pathlib import Path

from rich.markup import escape

from .verdict import clean

__all__ = ["print_bench", "write_bench_json", "fmt_seconds", "efficiency", "tte_text", "ttv_text"]


def write_bench_json(result: dict, path) -> None:
    # strict JSON: an exact estimator's infinite efficiency is null, with its variance.exact
    Path(path).write_text(json.dumps(clean(result), indent=1, allow_nan=False))


def fmt_seconds(s) -> str:
    if s is None:
        return "-"
    if s < 1e-3:
        return f"{s * 1e6:.0f} us"
    if s < 1:
        return f"{s * 1e3:.3g} ms"
    if s < 120:
        return f"{s:.3g} s"
    if s < 7200:
        return f"{s / 60:.3g} min"
    if s < 2 * 86400:
        return f"{s / 3600:.3g} h"
    return f"{s / 86400:.3g} d"


def efficiency(r) -> float | None:
    """A contestant's efficiency (inf for an exact one), whether read back from JSON or not."""
    if "variance" not in r:
        return None
    if r["variance"].get("exact"):
        return math.inf
    return r["efficiency"]["value"]


def _eff_text(r) -> str:
    e = efficiency(r)
    if e is None:
        return "-"
    if math.isinf(e):
        return "exact"
    ci = r["efficiency"].get("ci")
    return f"{_short(e)} [{_short(ci[0])}, {_short(ci[1])}]" if ci else _short(e)


def _short(x: float) -> str:
    """3 significant digits, exponent without padding: 5.78e3 (an unbounded interval end: inf)."""
    if x is None or not math.isfinite(x):
        return "inf" if x is not None and x > 0 else "-"
    if x == 0 or 1e-2 <= abs(x) < 1e3:
        return f"{x:.3g}"
    m, e = f"{x:.2e}".split("e")
    return f"{float(m):.3g}e{int(e)}"


def measured_text(result: dict) -> str:
    """For how many contestants the time to 1% was measured, and what '*' (extrapolated) means:
    the console's and the report's one sentence."""
    live = [r for sc in result["scenes"] for r in sc["contestants"] if "time_to_error" in r]
    extra = [r for r in live if "extrapolated" in r["time_to_error"]["0.01"]["how"]]
    cap = result.get("settings", {}).get("measure_cap")
    text = f"time to 1% measured for {len(live) - len(extra)} of {len(live)} contestants"
    if not extra:
        return text
    return text + "; * extrapolated along N^-1/2 past the top rung" + (
        f", where one render at the spp reaching 1% takes over {cap:g} s (--measure-cap)" if cap else "")


def tte_text(r, key) -> str:
    """A contestant's time to relative RMSE ``key`` as text (console and report): '<= t' when
    reached at the lowest rung, 't*' when extrapolated, 'never (error floor)', 'any (exact)'."""
    t = r.get("time_to_error", {}).get(key)
    if not t:
        return "-"
    if t["seconds"] is None:
        return "never (error floor)" if "floor" in t["how"] else "-"
    if t["how"].startswith("exact"):
        return "any (exact)"
    s = fmt_seconds(t["seconds"])
    return ("<= " + s) if t["how"].startswith("at most") else (s + "*" if "extrapolated" in t["how"] else s)


def ttv_text(r, key) -> str:
    """The suite's predicted time to detect a relative bias ``key``, as text."""
    t = (r.get("time_to_verdict") or {}).get(key)
    if not t:
        return "-"
    if t.get("seconds") is None:
        return "exact"
    return fmt_seconds(t["seconds"])


def print_bench(result: dict) -> None:
    from rich.table import Table
    from reports.console import console
    con = console()
    s = result["settings"]
    mits = result.get("mitsuba")
    peer = ""
    if mits:
        peer = f"; Mitsuba {mits['variant']}" + (" (no working libLLVM here: the scalar variant, much slower than LLVM)"
                                                 if "scalar" in str(mits["variant"]) else "")
    t = Table(title=f"furnace bench: {s['size']}x{s['size']} px, {s['rounds']} interleaved rounds, "
                    f"CIs at {1 - s['alpha']:.0%}{peer}", show_lines=False)
    for col, kw in (("scene", {"no_wrap": True}), ("renderer", {"no_wrap": True}),
                    ("variance/sample", {}), ("Mpaths/s", {"justify": "right"}),
                    ("efficiency 1/s [CI]", {}), ("to 1%", {"justify": "right"}), ("to 0.1%", {"justify": "right"}),
                    ("verdict 1%", {"justify": "right"}), ("bias", {})):
        t.add_column(col, overflow="fold", **kw)
    for sc in result["scenes"]:
        first = True
        for r in sorted(sc["contestants"], key=lambda r: -(efficiency(r) or -1)):
            name = sc["scene"] if first else ""
            first = False
            if r.get("error") and "variance" not in r:
                t.add_row(escape(name), escape(r["name"]), "", "", "", "", "", "", f"[bold red]failed[/] {escape(r['error'])}")
                continue
            v = r["variance"]
            var = "0 (exact)" if v["exact"] else f"{v['value']:.3g}"
            b = r["bias"]
            bias = f"[bold red]{b['value']:+.2%}[/] mean" if b.get("significant") and not v["exact"] else ""
            fl = r.get("floor") or {}
            if fl.get("significant"):
                bias += f" [bold red]RMSE floor {fl['value']:.2g}[/]"
            if r.get("error"):
                bias += f" [bold red]failed[/] {escape(r['error'])}"
            t.add_row(escape(name), escape(r["name"]), var, f"{r['paths_per_second'] / 1e6:.2f}", _eff_text(r), tte_text(r, "0.01"),
                      tte_text(r, "0.001"), ttv_text(r, "0.01"), bias)
    con.print(t)
    skipped = [(sc["scene"], sk) for sc in result["scenes"] for sk in sc["skipped"]]
    if skipped:
        con.print(f"skipped ({len(skipped)}):", markup=False)
        for scene, sk in skipped:
            con.print(f"  {scene} / {sk['name']}: {sk['reason']}", markup=False)
    con.print(measured_text(result), markup=False)
    con.print("'verdict 1%': the wall time the suite needs to detect a 1% bias at 99% power (its planner, from these "
              "measurements)", markup=False)
    con.print("cheapest per unit error (> significant at alpha, Holm over the scene's pairs; ~ within noise):")
    for sc in result["scenes"]:
        if sc["ranking"]["text"]:
            # a contestant with a significant mean bias is cheap at the wrong answer: marked, never a fair winner
            biased = [f"{r['name']} {r['bias']['value']:+.2%}" for r in sc["contestants"]
                      if (r.get("bias") or {}).get("significant") and not (r.get("variance") or {}).get("exact")]
            con.print(f"  {sc['scene']}: {sc['ranking']['text']}"
                      + (f"  [biased, so not comparable: {', '.join(biased)}]" if biased else ""), markup=False)
    if result.get("theory"):
        con.print("where theory orders the variances:")
        for th in result["theory"]:
            style = {"agrees": "green", "contradicts": "bold red"}.get(th["result"], "yellow")
            con.print(f"  [{style}]{th['result']}[/] {escape(th['scene'])}: {escape(th['claim'])}")
    m = result["machine"]
    con.print(f"machine: {m['cpu']}, {m['usable_cores']} of {m['cores']} cores; numpy {m['versions']['numpy']}"
              + (f"; Mitsuba {m['versions']['mitsuba']} variant {mits['variant']}" if mits else "")
              + f"; seed {s['seed']}; {result['seconds']:.0f} s; run {result.get('run_id', '-')}", markup=False)
