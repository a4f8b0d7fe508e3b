"""``furnace diagnose`` on the console: each axis's variations, then the conclusion."""
from __future__ import annotations

__all__ = ["print_diagnosis"]

_STYLE = {"biased": "[bold red]biased[/]", "unbiased": "[green]right[/]", "inconclusive": "[yellow]inconclusive[/]",
          "skipped": "[dim]skipped[/]", "failed": "[bold red]failed[/]"}


def _num(x, spec="+.3g"):
    return "-" if x is None else format(x, spec)


def print_diagnosis(d: dict) -> None:
    from rich.markup import escape
    from reports.console import console
    con = console()
    con.print(f"\n[bold]diagnosis[/] of {escape(d['renderer'])} on {escape(d['scene'])} ({d['tests']} tests, Holm at "
              f"alpha = {d['alpha']:g})", highlight=False)
    axes = []
    for s in d["steps"]:
        if s["axis"] not in axes:
            axes.append(s["axis"])
    for a in axes:
        con.print(f"  [bold]{a}[/]", highlight=False)
        for s in d["steps"]:
            if s["axis"] != a:
                continue
            if s["status"] in ("skipped", "failed"):
                con.print(f"    {escape(s['label'])}: {_STYLE[s['status']]} ({escape(s.get('reason', ''))})", highlight=False)
                continue
            ci = s.get("ci") or [None, None]
            con.print(f"    {escape(s['label'])}: {_STYLE[s['status']]}  bias {_num(s['bias'])} "
                      f"[{_num(ci[0])}, {_num(ci[1])}]  p (Holm) {_num(s['adjusted_p'], '.2g')}  detectable "
                      f"{_num(s['detectable'], '.2g')}", highlight=False)
    tr = d.get("trend")
    if tr:
        con.print(f"  [bold]sample-count trend[/] bias = {tr['constant']:+.3g} + {tr['inverse']:+.3g} / N  "
                  f"(constant {'significant' if tr['constant_significant'] else 'not significant'}, 1/N "
                  f"{'significant' if tr['inverse_significant'] else 'not significant'})", highlight=False)
    regs = [r for r in d.get("regions") or [] if r["significant"]]
    if d.get("regions"):
        con.print("  [bold]region[/] biased: " + (", ".join(f"{escape(r['region'])} ({r['bias']:+.3g})" for r in regs)
                                                  if regs else "no region departs from the closed form"), highlight=False)
    for a, why in (d.get("skipped_axes") or {}).items():
        con.print(f"  [dim]{a}: not run ({escape(why)})[/]", highlight=False)
    con.print(f"\n[bold]{escape(d['conclusion'])}[/]", highlight=False)
    if d.get("reproduce"):
        con.print("reproduce each axis:", highlight=False)
        for a, cmd in d["reproduce"].items():
            con.print(f"  {escape(cmd)}", highlight=False)
