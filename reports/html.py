"""``furnace report``: one self-contained HTML file (every image embedded, no network, no
script from elsewhere) plus the PNG plots beside it, from stored suite, validate and bench
results.

Read top to bottom: the answers first (is each renderer unbiased, which estimator
wins each scene), then the failing and skipped rows with their reasons, the
per-pixel images of failing and chosen cases, the bench's convergence and
efficiency plots and tables, and last what reproduces the report (settings,
seeds, versions, machine).
"""
from __future__ import annotations

import base64
import html
import math
import time
from pathlib import Path

import numpy as np

from .bench import efficiency, fmt_seconds, measured_text, tte_text, ttv_text
from .plots import case_figure, consistency_figure, convergence_figure, efficiency_figure, zmap_pair_figure
from .verdict import fmt_number, means_plan_most, means_plan_words

__all__ = ["write_report"]

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px auto;max-width:1280px;color:#222;
line-height:1.4;padding:0 16px}
h1{font-size:1.6em;margin-bottom:0}h2{border-bottom:2px solid #ddd;padding-bottom:4px;margin-top:2em}
h3{margin-bottom:.3em}
table{border-collapse:collapse;margin:8px 0;font-size:13px}th,td{border:1px solid #ddd;padding:3px 7px;
text-align:left;vertical-align:top}th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums}
.PASS{color:#1a7f37;font-weight:600}.FAIL{color:#cf222e;font-weight:700}.INCONCLUSIVE{color:#9a6700;
font-weight:700}.SKIP{color:#777}.agrees{color:#1a7f37}.contradicts{color:#cf222e;font-weight:700}
.undecided{color:#9a6700}.box{display:flex;gap:24px;flex-wrap:wrap}.card{border:1px solid #ddd;border-radius:6px;
padding:10px 14px;background:#fafafa}.big{font-size:1.15em}img{max-width:100%}.muted{color:#666;font-size:12px}
details summary{cursor:pointer;font-weight:600;margin:6px 0}code{background:#f3f3f3;padding:1px 4px}
"""


def _e(x) -> str:
    return html.escape(str(x))


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{_e(alt)}">'


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text)[:80]


# ------------------------------------------------------------------ verdicts
def _by_renderer(res: dict) -> dict:
    cases = res.get("cases", {})
    out: dict = {}
    for r in res["results"]:
        info = cases.get(r["case"])
        # (the adapter's heading; a result stored before it had one is grouped by its spec)
        who = (info.get("group") or info["renderer"].split("?")[0]) if info else "variance orderings and comparisons"
        out.setdefault(who, []).append(r)
    return out


def _verdict_answer(res: dict) -> str:
    rows = []
    for who, rs in _by_renderer(res).items():
        n = {s: sum(1 for r in rs if r["status"] == s) for s in ("PASS", "FAIL", "INCONCLUSIVE", "SKIP")}
        fails = sorted({r["case"] for r in rs if r["status"] == "FAIL"})
        if n["FAIL"]:
            word = f'<span class="FAIL">biased or wrong: {n["FAIL"]} failing checks</span> in ' + ", ".join(
                _e(c) for c in fails[:6]) + (" ..." if len(fails) > 6 else "")
        elif n["INCONCLUSIVE"]:
            word = f'<span class="INCONCLUSIVE">no failure, but {n["INCONCLUSIVE"]} checks could not see the target</span>'
        else:
            word = '<span class="PASS">unbiased within the target on every judged case</span>'
        rows.append(f"<tr><td>{_e(who)}</td><td>{word}</td><td class=num>{n['PASS']}</td><td class=num>{n['FAIL']}"
                    f"</td><td class=num>{n['INCONCLUSIVE']}</td><td class=num>{n['SKIP']}</td></tr>")
    reached = res.get("reached", {})
    return (f"<h3>{_e(res.get('title', res.get('command', 'verdict')))}</h3>"
            f"<p class=muted>run {_e(res['run_id'])}: Holm-Bonferroni at alpha = {res['alpha']:g}, target bias "
            f"{res['target_bias']:g} (relative, 99% power), reached in {reached.get('target_reached')} of "
            f"{reached.get('bias_tests')} bias tests; {res['seconds']:.1f} s</p>"
            "<table><tr><th>renderer</th><th>answer</th><th>PASS</th><th>FAIL</th><th>INCONCLUSIVE</th>"
            "<th>SKIP</th></tr>" + "".join(rows) + "</table>")


def _row_html(r) -> str:
    bias = fmt_number(r.get("bias"), "+.2e")
    if r.get("ci"):
        bias += f" [{fmt_number(r['ci'][0], '+.1e')}, {fmt_number(r['ci'][1], '+.1e')}]"
    det = r.get("detectable_at_threshold") if r.get("detectable_at_threshold") is not None else r.get("detectable_bias")
    why = r.get("reason") or (r.get("message") if r["status"] in ("FAIL", "SKIP") else "")
    p = r.get("adjusted_p") if r.get("adjusted_p") is not None else r.get("p_value")
    if r["status"] == "SKIP":
        p = None
    return (f"<tr><td>{_e(r['case'])}</td><td>{_e(r.get('name', ''))}</td><td class='{r['status']}'>{r['status']}"
            f"</td><td class=num>{fmt_number(p, '.2g')}</td><td class=num>{_e(bias)}</td>"
            f"<td class=num>{fmt_number(det, '.2e')}</td><td>{_e(why)}</td></tr>")


_HEAD = ("<tr><th>case</th><th>check</th><th>verdict</th><th>p (Holm)</th><th>bias [CI]</th><th>detectable</th>"
         "<th>reason</th></tr>")


def _verdict_rows(res: dict) -> str:
    bad = [r for r in res["results"] if r["status"] != "PASS"]
    ok = [r for r in res["results"] if r["status"] == "PASS"]
    out = [f"<h3>Failing, inconclusive and skipped rows ({len(bad)})</h3>"]
    out.append("<table>" + _HEAD + "".join(_row_html(r) for r in bad) + "</table>" if bad else "<p>none</p>")
    out.append(f"<details><summary>the {len(ok)} passing rows</summary><table>{_HEAD}"
               + "".join(_row_html(r) for r in ok) + "</table></details>")
    if res.get("notes"):
        out.append("<details><summary>notes</summary><ul>" + "".join(f"<li>{_e(n)}</li>" for n in res["notes"])
                   + "</ul></details>")
    if res.get("plans"):
        out.append(_plans(res))
    return "".join(out)


def _plans(res: dict) -> str:
    """The cost of each case's verdict: its plan, what set its spp, and the samples the image-mean
    test used over the information limit n* (a z test's with known variance at the same promise)."""
    im = {r["case"]: r for r in res["results"] if r.get("name") == "image-mean"}
    used = {k: r.get("samples_over_limit") for k, r in im.items() if r.get("samples_over_limit") is not None}
    rows = []
    for name, p in res["plans"].items():
        q = p.get("planned_over_limit")
        planned = fmt_number(q, ".3g") if q is not None else "n* = 0 in the pilot"
        # the batches rendered, where the first look's re-plan or the precision rounds changed the plan's
        got = (im.get(name) or {}).get("batches")
        done = f" (rendered {got})" if got and got != p["batches"] else ""
        if means_plan_most(p):
            expect = p.get("expected_batches")
            done += (f"<br><span class=muted>up to {p['most_batches']} batches if its spread is wider "
                     f"(planned {means_plan_words(p)}" + (f"; its round expected to take it to {expect}" if expect else "")
                     + ")</span>")
        rows.append(f"<tr><td>{_e(name)}</td><td class=num>{p['batches']} x {p['spp']}{done}</td><td>{_e(p['set_by'])}</td>"
                    f"<td class=num>{planned}</td>"
                    f"<td class=num>{fmt_number(used.get(name), '.3g')}</td></tr>")
    return ("<details><summary>the cost of each verdict: the plan, what set its samples, samples over the "
            "information limit</summary><table><tr><th>case</th><th>batches x spp</th><th>set by</th>"
            "<th>planned / n*</th><th>used / n*</th></tr>" + "".join(rows) + "</table>"
            "<p class=muted>n* = ((z<sub>1-a/2</sub> + z<sub>0.99</sub>) &sigma; / target)<sup>2</sup>: the fewest "
            "samples per pixel a z test with known variance needs to see the target at Holm's strictest threshold "
            "a with 99% power; used / n* from the final data (se, batches, spp); planned below 1 where a case's "
            "planned batches are sized low for its round to complete (images only, pixels not declared "
            "independent).</p></details>")


def _zmap(images: dict, case: str | None, store):
    from harness.io.exr import read_layers
    if not case or case not in images:
        return None
    path = _image_path(images[case], store)
    if not path.exists():
        return None
    try:
        return read_layers(path)["z"]
    except Exception:  # noqa: BLE001 - a damaged image leaves the figure out, not the report
        return None


def _comparison(c: dict, out: Path, store) -> str:
    """A comparison: the verdict per case with its bias difference, variance, time and efficiency
    ratios and their intervals; the two runs' z-maps side by side for each case that got worse."""
    n = c["counts"]
    head = ", ".join(f"{v} {k}" for k, v in n.items() if v)
    rows = []
    for case in c["cases"]:
        by = {m["name"]: m for m in case["measures"]}

        def cell(name, fmt=".3g"):
            m = by.get(name)
            if m is None or m.get("estimate") is None:
                return _e((m or {}).get("reason") or "-")
            txt = (f"{fmt_number(m['estimate'], fmt)} [{fmt_number(m['ci'][0], fmt)}, {fmt_number(m['ci'][1], fmt)}]")
            return _e(txt + ("" if name == "efficiency" else f" {m['verdict'] if m['judged'] else 'not judged'}"))
        cls = {"worse": "FAIL", "inconclusive": "INCONCLUSIVE", "same": "PASS", "better": "PASS"}.get(case["verdict"], "")
        rows.append(f"<tr><td>{_e(case['case'])}</td><td class='{cls}'>{_e(case['verdict'])}</td>"
                    f"<td class=num>{cell('bias', '+.2e')}</td><td class=num>{cell('variance')}</td>"
                    f"<td class=num>{cell('time')}</td><td class=num>{cell('efficiency')}</td>"
                    f"<td>{_e(case.get('note', ''))}</td></tr>")
    figs = []
    for case in c["cases"]:
        if case["verdict"] != "worse":
            continue
        zb = _zmap(c["images"]["base"], (case.get("base") or {}).get("case"), store)
        zn = _zmap(c["images"]["new"], (case.get("new") or {}).get("case"), store)
        if zb is None and zn is None:
            figs.append(f"<p class=muted>{_e(case['case'])}: no stored images of either run to draw</p>")
            continue
        fig = zmap_pair_figure(case["case"], {"base": zb, "new": zn}, out / f"compare-{_slug(case['case'])}.png")
        figs.append(_img(Path(fig), f"z-maps {case['case']}"))
    src = c.get("sources", {})
    return (f"<h2>Comparison: {_e(src.get('base'))} against {_e(src.get('new'))}</h2>"
            f"<p>{_e(head)}; Holm at alpha = {c['alpha']:g}; time per sample: {_e(c['time'])}"
            + (f" ({_e(c['time_note'])})" if c.get("time_note") else "") + "</p>"
            "<table><tr><th>case</th><th>verdict</th><th>bias difference [CI]</th><th>variance ratio [CI]</th>"
            "<th>time ratio [CI]</th><th>efficiency ratio [CI]</th><th>note</th></tr>" + "".join(rows) + "</table>"
            + "".join(figs))


def _ladders(res: dict, out: Path) -> str:
    """The bias ladder of every consistency row (its figure, with the fit and its band)."""
    rows = [r for r in res["results"] if r.get("name") == "consistency" and r["status"] != "SKIP"
            and (r.get("extra") or {}).get("rungs")]
    if not rows:
        return ""
    parts = ["<h3>Consistency: the bias against N</h3>"]
    for r in rows:
        x = r["extra"]
        fig = consistency_figure(r, out / f"consistency-{_slug(r['case'])}.png")
        parts.append(f"<p><b>{_e(r['case'])}</b>: {_e(x.get('verdict', r['status']))}, rate "
                     f"{fmt_number(x.get('rate'), '.2f')} (allowed {fmt_number(x['rate_range'][0], '.2f')} to "
                     f"{fmt_number(x['rate_range'][1], '.2f')}), limit {fmt_number(r.get('bias'), '+.3g')}</p>"
                     + _img(Path(fig), f"bias ladder {r['case']}"))
    return "".join(parts)


def _chosen_cases(res: dict, patterns) -> list:
    images = res.get("images", {})
    failing = {r["case"] for r in res["results"] if r["status"] == "FAIL"}
    if patterns:
        chosen = [c for c in images if any(p in c for p in patterns)]
    else:
        seen, chosen = set(), []
        for c in images:
            scene = res.get("cases", {}).get(c, {}).get("scene", c)
            if scene not in seen:
                seen.add(scene)
                chosen.append(c)
    return [c for c in images if c in failing] + [c for c in chosen if c not in failing]


def _flip(layers):
    import flip_evaluator as flip
    ref = layers["reference"]
    mean = np.nan_to_num(layers["mean"], nan=0.0)
    r = np.where(np.isfinite(ref), ref, mean)                   # untested pixels: no error
    out = flip.evaluate(np.maximum(r, 0).astype(np.float32), np.maximum(mean, 0).astype(np.float32), "HDR",
                        applyMagma=False)
    m = np.asarray(out[0], float)
    return (m[..., 0] if m.ndim == 3 else m), float(out[1])


def _image_path(stored: str, store) -> Path:
    """A stored image path: absolute (since 2026-12-17), or relative to the folder a run was
    started from (before), which is the store's parent for the default store ``.furnace``."""
    path = Path(stored)
    if not path.is_absolute() and not path.exists() and store is not None:
        for base in (Path(store.root).absolute().parent, Path(store.root).absolute()):
            if (base / path).exists():
                return base / path
    return path


def _case_images(res: dict, out: Path, patterns, store=None) -> str:
    from harness.io.exr import read_layers
    parts = []
    failing = {r["case"] for r in res["results"] if r["status"] == "FAIL"}
    for c in _chosen_cases(res, patterns):
        path = _image_path(res["images"][c], store)
        if not path.exists():
            parts.append(f"<p class=muted>{_e(c)}: image file {_e(path)} is gone</p>")
            continue
        layers = read_layers(path)
        fmap, fmean = _flip(layers)
        png = case_figure(c + (" (FAIL)" if c in failing else ""), layers,
                          out / f"case-{_slug(res['run_id'])}-{_slug(c)}.png", fmap, fmean)
        parts.append(f"<h3>{_e(c)}{' <span class=FAIL>FAIL</span>' if c in failing else ''}</h3>"
                     f"{_img(Path(png), c)}<p class=muted>layers: {_e(path)}</p>")
    if not parts:
        return ""
    return ("<h2>Per-pixel images</h2><p class=muted>Every failing case and the chosen ones (default: the first "
            "case of each scene). Relative error and z-score use a diverging map with symmetric limits; the "
            "z-score is each pixel's error (channel sum) over its standard error from the batch means; FLIP is "
            "NVIDIA's perceptual difference (HDR) of the mean against the closed form.</p>" + "".join(parts))


# ------------------------------------------------------------------ stress
def _diagnosis(d: dict) -> str:
    """furnace diagnose: the conclusion first, then each variation with its test, the regions, the
    axes not run, and the command of each axis."""
    def num(x, spec="+.3g"):
        return "-" if x is None else format(x, spec)
    rows = []
    for st in d["steps"]:
        ci = st.get("ci") or [None, None]
        rows.append(f"<tr><td>{_e(st['axis'])}</td><td>{_e(st['label'])}</td><td>{_e(st['status'])}</td>"
                    f"<td>{num(st.get('bias'))} [{num(ci[0])}, {num(ci[1])}]</td><td>{num(st.get('adjusted_p'), '.2g')}"
                    f"</td><td>{_e(st.get('reason', ''))}</td></tr>")
    regs = "".join(f"<tr><td>{_e(r['region'])}</td><td>{r['pixels']}</td><td>{num(r['bias'])}</td>"
                   f"<td>{num(r['adjusted_p'], '.2g')}</td><td>{'yes' if r['significant'] else 'no'}</td></tr>"
                   for r in d.get("regions") or [])
    skipped = "".join(f"<li>{_e(a)}: {_e(w)}</li>" for a, w in (d.get("skipped_axes") or {}).items())
    cmds = "".join(f"<li><code>{_e(c)}</code></li>" for c in (d.get("reproduce") or {}).values())
    return (f"<h3>Diagnosis of {_e(d['renderer'])} on {_e(d['scene'])}</h3><p><b>{_e(d['conclusion'])}</b></p>"
            f"<p class=muted>{d['tests']} tests, Holm at alpha = {d['alpha']:g}</p>"
            "<table><tr><th>axis</th><th>variation</th><th>status</th><th>bias [CI]</th><th>p (Holm)</th>"
            "<th>reason</th></tr>" + "".join(rows) + "</table>"
            + ("<table><tr><th>region</th><th>pixels</th><th>bias</th><th>p (Holm)</th><th>biased</th></tr>"
               + regs + "</table>" if regs else "")
            + (f"<p>not run:</p><ul>{skipped}</ul>" if skipped else "")
            + (f"<p>reproduce each axis:</p><ul>{cmds}</ul>" if cmds else ""))


def _stress(v: dict, out: Path) -> str:
    """The stress families of a ``furnace stress`` verdict: per family what it sweeps and why,
    the bias and variance plot, and per renderer the variance exponent, the first failing value
    and the counts of non-finite, negative and absurdly large samples with the first's place."""
    from .plots import stress_figure
    parts = ["<h2>Stress: the numerical edges</h2>"]
    for f in v["stress"]:
        slug = _slug(f["family"])
        png = stress_figure(f, out / f"stress-{slug}.png")
        rows = []
        for r in f["renderers"]:
            exp = r.get("variance_exponent")
            bad = ", ".join(f"{r[k]} {label}" for k, label in (("nonfinite", "non-finite"), ("negative", "negative"),
                                                                ("huge", "absurdly large")) if r.get(k)) or "none"
            firsts = []
            for m in f["members"]:
                if m["name"] != r["name"]:
                    continue
                for k, at in (m.get("first") or {}).items():
                    firsts.append(f"{k} at {m['value']:g}: pixel ({at['row']}, {at['col']}), seed {at['seed']}")
            rows.append("<tr>" + "".join(f"<td>{_e(x)}</td>" for x in (
                r["name"], "-" if exp is None else f"({r.get('exponent_of', 'p')})^{exp:+.2f}",
                "-" if r["first_failure"] is None else f"{r['first_failure']:g}", bad, "; ".join(firsts[:3]) or "-"))
                + "</tr>")
        parts.append(f"<h3 id='stress-{slug}'>{_e(f['family'])}</h3><p>{_e(f['parameter'])}: "
                     + _e(", ".join(f"{x:g}" for x in f["values"])) + f"</p><p class=muted>{_e(f['why'])}</p>"
                     + (f"<p>theory: {_e(f['expect'])}</p>" if f.get("expect") else "")
                     + "<table><tr><th>renderer</th><th>variance grows as</th><th>first FAIL at</th>"
                     + "<th>bad samples</th><th>first of each</th></tr>" + "".join(rows) + "</table>"
                     + _img(Path(png), f"stress {f['family']}"))
    return "".join(parts)


# ------------------------------------------------------------------ bench
def _winners(bench: dict) -> str:
    rows = []
    for sc in bench["scenes"]:
        rk = sc["ranking"]
        if not rk["order"]:
            continue
        # a contestant with a significant mean bias is cheap at the wrong answer: never the winner
        biased = {r["name"]: r["bias"]["value"] for r in sc["contestants"]
                  if (r.get("bias") or {}).get("significant") and not (r.get("variance") or {}).get("exact")}
        order = [n for n in rk["order"] if n not in biased]
        note = ("; biased, so not comparable: " + ", ".join(f"{n} {v:+.2%}" for n, v in biased.items())) if biased else ""
        if not order:
            rows.append(f"<tr><td>{_e(sc['scene'])}</td><td class=big><b>none unbiased</b></td>"
                        f"<td>{_e(rk['text'] + note)}</td></tr>")
            continue
        # those the best is not shown to beat (each pair's own test, not the chain of neighbours)
        beaten = {p["worse"] for p in rk["pairs"] if p["better"] == order[0] and p.get("significant")}
        level = [order[0]] + [n for n in order[1:] if n not in beaten]
        win = _e(order[0]) if len(level) == 1 else "within noise: " + ", ".join(_e(t) for t in level)
        rows.append(f"<tr><td>{_e(sc['scene'])}</td><td class=big><b>{win}</b></td><td>{_e(rk['text'] + note)}</td></tr>")
    return ("<table><tr><th>scene</th><th>cheapest per unit error</th><th>full ranking (&gt; significant, "
            "~ within noise)</th></tr>" + "".join(rows) + "</table>")


def _bench_table(sc: dict) -> str:
    rows = []
    for r in sorted(sc["contestants"], key=lambda r: -(efficiency(r) or -1)):
        if "variance" not in r:
            rows.append(f"<tr><td>{_e(r['name'])}</td><td colspan=8 class=FAIL>failed: {_e(r.get('error'))}</td></tr>")
            continue
        v = r["variance"]
        e = efficiency(r)
        ci = r["efficiency"].get("ci")
        eff = "exact" if math.isinf(e) else f"{e:.3g}" + (f" [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else "")
        vci = v.get("ci")
        var = "0 (exact)" if v["exact"] else f"{v['value']:.3g}" + (f" [{vci[0]:.3g}, {vci[1]:.3g}]" if vci else "")
        th = r.get("theory_variance")
        b = r["bias"]
        bias = (f"<span class=FAIL>{b['value']:+.2%}</span>" if b.get("significant")
                else f"{b['value']:+.1e}")
        fl = r.get("floor") or {}
        if fl.get("significant"):
            bias += f"<br><span class=FAIL>RMSE floor {fl['value']:.2g}</span>"
        sps = r["seconds_per_spp"]
        rows.append(f"<tr><td>{_e(r['name'])}</td><td class=num>{var}</td><td class=num>"
                    f"{'' if th is None else f'{th:.4g}'}</td><td class=num>{fmt_seconds(sps['median'])} "
                    f"({fmt_seconds(sps['min'])}-{fmt_seconds(sps['max'])})</td><td class=num>{eff}</td>"
                    f"<td class=num>{_e(tte_text(r, '0.01'))}</td><td class=num>{_e(tte_text(r, '0.001'))}</td>"
                    f"<td class=num>{_e(ttv_text(r, '0.01'))}"
                    f"</td><td class=num>{bias}</td></tr>")
    skipped = "".join(f"<li>{_e(s['name'])}: {_e(s['reason'])}</li>" for s in sc["skipped"])
    return ("<table><tr><th>renderer</th><th>variance / sample [CI]</th><th>closed form</th><th>s per spp "
            "(range)</th><th>efficiency 1/s [CI]</th><th>to 1%</th><th>to 0.1%</th><th>verdict at 1%</th>"
            "<th>bias</th></tr>" + "".join(rows) + "</table>"
            + (f"<details><summary>skipped ({len(sc['skipped'])})</summary><ul>{skipped}</ul></details>"
               if skipped else ""))


def _bench(bench: dict, out: Path) -> str:
    s = bench["settings"]
    parts = [f"<h2>Bench: error against run time</h2><p class=muted>run {_e(bench.get('run_id', '-'))}: "
             f"{s['size']}x{s['size']} px, {s['rounds']} interleaved rounds per contestant, CIs at "
             f"{1 - s['alpha']:.0%}. Variance per sample: mean over exact pixels of Var/reference^2. Efficiency = "
             f"1 / (variance x seconds per spp); the time to relative RMSE e is 1 / (efficiency e^2). "
             f"{_e(measured_text(bench))}. 'verdict at 1%': wall time the suite's planner predicts to detect a "
             "1% bias at 99% power.</p>"]
    th = bench.get("theory") or []
    if th:
        parts.append("<h3>Where theory orders the estimators</h3><table><tr><th>scene</th><th>claim</th>"
                     "<th>measured</th><th>why</th></tr>" + "".join(
                         f"<tr><td>{_e(t['scene'])}</td><td>{_e(t['claim'])}</td><td class='{t['result']}'>"
                         f"{t['result']}</td><td class=muted>{_e(t['why'])}</td></tr>" for t in th) + "</table>")
    for sc in bench["scenes"]:
        if not any("variance" in r for r in sc["contestants"]):
            continue
        slug = _slug(sc["scene"])
        head = f"<h3 id='bench-{slug}'>{_e(sc['scene'])}</h3><p><b>{_e(sc['ranking']['text'])}</b></p>" + _bench_table(sc)
        measured = [r for r in sc["contestants"] if "variance" in r]
        exact = [r["name"] for r in measured if r["variance"]["exact"]]
        if len(exact) == len(measured):
            # nothing converges: every render is the answer (zero variance), so there is no curve to draw
            parts.append(head + f"<p class=muted>every contestant is exact here (zero variance: {_e(', '.join(exact))}): "
                                "each render is the answer, so there is no convergence or efficiency to plot.</p>")
            continue
        conv = convergence_figure(sc, out / f"convergence-{slug}.png")
        eff = efficiency_figure(sc, out / f"efficiency-{slug}.png")
        note = (f"<p class=muted>exact (zero variance, not plotted): {_e(', '.join(exact))}</p>" if exact else "")
        parts.append(head + note + _img(Path(eff), f"efficiency {sc['scene']}") + _img(Path(conv), f"convergence {sc['scene']}"))
    return "".join(parts)


# ------------------------------------------------------------------ reproduce
def _reproduce(results) -> str:
    parts = ["<h2>Reproduce</h2>"]
    for res in results:
        if res.get("format", "").startswith("furnace-compare"):
            src = res.get("sources") or {}
            parts.append(f"<h3>compare run {_e(res.get('run_id', '-'))}</h3><p>base: {_e(src.get('base'))}; new: "
                         f"{_e(src.get('new'))}; time per sample: {_e(res.get('time'))} ({_e(res.get('time_note'))})</p>")
            continue
        m = res.get("machine", {})
        vers = ", ".join(f"{k} {v}" for k, v in m.get("versions", {}).items() if v)
        cmd = res.get("command", "bench" if res.get("format", "").startswith("furnace-bench") else "?")
        parts.append(f"<h3>{_e(cmd)} run {_e(res.get('run_id', '-'))}</h3><p>machine: {_e(m.get('cpu'))}, "
                     f"{_e(m.get('usable_cores'))} of {_e(m.get('cores'))} cores, {_e(m.get('platform'))}, "
                     f"Python {_e(m.get('python'))}; {_e(vers)}"
                     + (f"; Mitsuba variant {_e(res['mitsuba']['variant'])}" if res.get("mitsuba") else "")
                     + f"</p><details><summary>settings and seeds</summary><pre>{_e(_settings_text(res))}</pre>"
                       "</details>")
    return "".join(parts)


def _settings_text(res) -> str:
    import json
    return json.dumps(res.get("settings", {}), indent=1, sort_keys=True, default=str)


def write_report(results: list, out_dir, *, store=None, cases=None) -> Path:
    """Writes ``index.html`` and the PNGs into ``out_dir``; returns the HTML's path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    verdicts = [r for r in results if r.get("format", "").startswith("furnace-verdict")]
    benches = [r for r in results if r.get("format", "").startswith("furnace-bench")]
    comparisons = [r for r in results if r.get("format", "").startswith("furnace-compare")]
    body = ["<h1>furnace report</h1>",
            f"<p class=muted>written {time.strftime('%Y-%m-%d %H:%M:%S')} from runs "
            + ", ".join(_e(r.get("run_id", "-")) for r in results) + "</p>", "<h2>Answers</h2><div class=box>"]
    if verdicts:
        body.append("<div class=card><b>Is every renderer unbiased?</b>"
                    + "".join(_verdict_answer(v) for v in verdicts) + "</div>")
    if benches:
        body.append("<div class=card><b>Which estimator is cheapest per unit error?</b>"
                    + "".join(_winners(b) for b in benches) + "</div>")
    if comparisons:
        body.append("<div class=card><b>Did anything get worse?</b><ul>" + "".join(
            f"<li>{_e((c.get('sources') or {}).get('new'))} against {_e((c.get('sources') or {}).get('base'))}: "
            + ", ".join(f"{n} {w}" for w, n in (c.get("counts") or {}).items() if n) + "</li>" for c in comparisons)
            + "</ul></div>")
    body.append("</div>")
    for v in verdicts:
        body.append(f"<h2>Verdict: {_e(v.get('title', ''))}</h2>"
                    + (_diagnosis(v["diagnosis"]) if v.get("diagnosis") else "")   # the answer before the rows
                    + _verdict_rows(v) + _ladders(v, out) + _case_images(v, out, cases, store))
        if v.get("stress"):
            body.append(_stress(v, out))
    for b in benches:
        body.append(_bench(b, out))
    for c in comparisons:
        body.append(_comparison(c, out, store))
    body.append(_reproduce(results))
    page = ("<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>furnace report</title>"
            f"<style>{CSS}</style></head><body>" + "".join(body) + "</body></html>\n")
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path
