"""``furnace stress`` on the console: per family, each value and renderer, then the growth of
the variance along the sweep and the first failing value."""
from __future__ import annotations

__all__ = ["print_stress"]


def _v(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def print_stress(families: list) -> None:
    from rich.markup import escape
    from reports.console import console
    con = console()
    for f in families:
        con.print(f"\n[bold]{f['family']}[/]: {escape(f['parameter'])}  ({escape(f['expect'] or 'no ordering claimed')})",
                  highlight=False)
        for r in f["renderers"]:
            ms = [m for m in f["members"] if m["name"] == r["name"]]
            cells = []
            for m in ms:
                st = {"PASS": "ok", "FAIL": "[bold red]FAIL[/]", "INCONCLUSIVE": "[yellow]inc[/]",
                      "SKIP": "[dim]skip[/]"}[m["status"]]
                bias = "" if m["bias"] is None else f" {m['bias']:+.1e}"
                cells.append(f"{m['value']:g}: {st}{bias} v={_v(m['variance'], '.2g')}")
            exp = r["variance_exponent"]
            tail = (f"; variance ~ ({r.get('exponent_of', 'p')})^{exp:+.2f}" if exp is not None else "") + \
                   (f"; first FAIL at {r['first_failure']:g}" if r["first_failure"] is not None else "") + \
                   "".join(f"; [bold red]{r[k]} {label}[/]" for k, label in
                           (("nonfinite", "non-finite"), ("negative", "negative"), ("huge", "absurdly large"))
                           if r.get(k))
            con.print(f"  {escape(r['name'])}: " + " | ".join(cells) + tail, highlight=False, soft_wrap=True)
            for m in ms:
                for k, at in m.get("first", {}).items():
                    where = f"row {at['row']}, column {at['col']}" + (f", sample {at['sample']}" if "sample" in at else "")
                    con.print(f"    first {k} sample at {m['value']:g}: {where}, seed {at['seed']}", highlight=False)
