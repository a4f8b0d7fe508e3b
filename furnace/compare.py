"""``furnace compare`` and ``furnace baseline``: did a change make the renderer worse?

    furnace baseline save latest -o furnace-baseline.json      # statistics only, a few kB per case
    furnace validate --renderer 'cmd:...' --baseline furnace-baseline.json
    furnace compare BASE NEW                                   # run ids, --json verdicts or baselines
    furnace compare --render mitsuba:path mitsuba:direct --scenes closed-furnace-0.5   # interleaved: paired time
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path

from harness.errors import EXIT_CODES, FurnaceError

from . import args as T

__all__ = ["add_commands", "compare_with_baseline", "load_side", "plan_against_baseline"]

TOLERANCES = {"variance_tolerance": 0.05, "time_tolerance": 0.10}


def _tolerance(name):
    return T.number(name, lambda v: 0 <= v < 10, "a number in [0, 10)")


def add_compare_options(sp, *, sides: bool) -> None:
    """The options of a comparison (``furnace compare``; ``validate --baseline`` takes the same)."""
    if sides:
        sp.add_argument("base", nargs="?", help="the base: a run id (or 'latest'), a --json verdict or a baseline file")
        sp.add_argument("new", nargs="?", help="the new run: a run id (or 'latest'), a --json verdict or a baseline")
    sp.add_argument("--variance-tolerance", type=_tolerance("variance-tolerance"), default=0.05,
                    help="a per-sample variance ratio within 1 +- this is the same (default 0.05)")
    sp.add_argument("--time-tolerance", type=_tolerance("time-tolerance"), default=0.10,
                    help="a time-per-sample ratio within 1 +- this is the same (default 0.10)")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--compare-time", action="store_true",
                   help="judge time per sample though the runs were not interleaved (another time, or machine)")
    g.add_argument("--ignore-time", action="store_true", help="report time per sample, never judge it")
    sp.add_argument("--markdown", metavar="PATH", default=None,
                    help="write the comparison as Markdown (worse cases first); also $GITHUB_STEP_SUMMARY when set")
    sp.add_argument("--compare-junit", metavar="PATH", default=None, help="write the comparison's JUnit XML, a row per case")


def add_commands(sub):
    sp = sub.add_parser("compare", help="compare two runs of a renderer: same, better, worse, inconclusive per case")
    add_compare_options(sp, sides=True)
    sp.add_argument("--render", nargs=2, metavar=("BASE_SPEC", "NEW_SPEC"), default=None,
                    help="render both renderers now, their batches interleaved (paired time per sample)")
    sp.add_argument("--scenes", nargs="+", metavar="SCENE", default=None, help="with --render: the scenes")
    sp.add_argument("--profile", choices=["quick", "full"], default="quick", help="with --render: the profile")
    sp.add_argument("--seed", type=T.seed, default=0, help="with --render: the run seed")
    sp.add_argument("--workers", type=T.positive_int, default=None)
    sp.add_argument("--alpha", type=T.alpha, default=0.01, help="family-wise false-positive rate (default 0.01)")
    sp.add_argument("--target-bias", type=T.positive_float("target-bias"), default=0.01,
                    help="the bias difference each case should detect with 99%% power (default 0.01)")
    sp.add_argument("--store", default=None)
    sp.add_argument("--json", metavar="PATH", default=None, help="write the comparison as JSON")
    sp.add_argument("--report", metavar="DIR", default=None, help="also write the HTML report of the comparison")
    sp.add_argument("--no-progress", action="store_true")
    sp.set_defaults(func=cmd_compare)
    sp = sub.add_parser("baseline", help="save a run's statistics as a baseline file to keep in a repository")
    bs = sp.add_subparsers(dest="action", metavar="save")
    save = bs.add_parser("save", help="furnace baseline save RUN -o furnace-baseline.json")
    save.add_argument("run", help="a run id, 'latest', or a --json verdict")
    save.add_argument("-o", "--output", required=True, metavar="PATH")
    save.add_argument("--store", default=None)
    save.set_defaults(func=cmd_baseline_save)
    sp.set_defaults(func=lambda a: (_ for _ in ()).throw(FurnaceError("furnace baseline: give an action: save")))


def load_side(which: str, store_dir=None) -> dict:
    """A comparison's side: a file (baseline, --json verdict, stored result) or a run id in the store."""
    if which is None:
        raise FurnaceError("compare: give BASE and NEW (run ids, verdict JSON or baseline files), or --render")
    p = Path(which)
    if p.suffix == ".json" or p.is_file():
        try:
            doc = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise FurnaceError(f"{which}: no such file") from None
        except (OSError, ValueError, UnicodeDecodeError) as e:
            raise FurnaceError(f"{which}: not readable as JSON ({e})") from None
        if not isinstance(doc, dict):
            raise FurnaceError(f"{which}: not a furnace baseline or verdict")
        doc.setdefault("source", str(p))
        return doc
    from harness.store import RunStore
    store = RunStore(store_dir, create=False)
    rid = which
    if which == "latest":
        rid = store.latest(("suite", "validate"))
        if rid is None:
            raise FurnaceError("compare: no stored suite or validate run in the store")
    doc = store.load_result(rid)
    doc.setdefault("source", f"run {rid}")
    return doc


def _time_mode(base_doc, new_doc, args, paired: bool) -> tuple[str, str]:
    from harness.compare import machine_matches
    if paired:
        return "paired", "interleaved in one run"
    same = machine_matches(base_doc.get("machine"), new_doc.get("machine"))
    if args.ignore_time:
        return "not compared", "--ignore-time"
    known = bool(base_doc.get("machine")) and bool(new_doc.get("machine"))
    where = ("at different times on the same machine" if same else "on different machines" if known else
             "on machines not named on both sides, a --json verdict naming none")
    if args.compare_time:
        return "unpaired", f"taken {where}: judged because --compare-time was given"
    why = ("this machine's speed drifts (2x within minutes was measured here), so times of runs made apart are not "
           "samples of one distribution" if same else "another machine's speed says nothing of this one's" if known
           else "times from machines not known to be the same say nothing of each other")
    return "not compared", (f"taken {where}: {why}; --compare-time judges them anyway, furnace compare --render "
                            "interleaves the two (paired)")


def _match(base: dict, new: dict) -> tuple[dict, dict]:
    """Cases matched by name, then by scene and size where each side has one case of it (another
    renderer of the same scene: "scene / base -> new"); the rest as they are (in one side only)."""
    b, n = dict(base), dict(new)
    out_b, out_n = {}, {}
    b = {k: {**v, "case": k} for k, v in b.items()}          # (each side's own name: its images)
    n = {k: {**v, "case": k} for k, v in n.items()}
    for k in [k for k in b if k in n]:
        out_b[k], out_n[k] = b.pop(k), n.pop(k)
    def by_scene(d):
        g = {}
        for k, v in d.items():
            g.setdefault((v["scene"], v["size"]), []).append(k)
        return g
    gb, gn = by_scene(b), by_scene(n)
    for key, ks in gb.items():
        if len(ks) == 1 and len(gn.get(key, [])) == 1:
            kb, kn = ks[0], gn[key][0]
            name = f"{key[0]} / {b[kb]['renderer']} -> {n[kn]['renderer']}"
            out_b[name], out_n[name] = b.pop(kb), n.pop(kn)
    out_b.update(b)
    out_n.update(n)
    return out_b, out_n


def run_comparison(base_doc: dict, new_doc: dict, args, *, paired: bool = False):
    from harness.compare import compare, load_stats
    base, _ = load_stats(base_doc)
    new, _ = load_stats(new_doc)
    base, new = _match(base, new)
    mode, note = _time_mode(base_doc, new_doc, args, paired)
    cmp = compare(base, new, alpha=args.alpha, target=args.target_bias, variance_tolerance=args.variance_tolerance,
                  time_tolerance=args.time_tolerance, time=mode, time_note=note)
    cmp.notes.append(f"base: {base_doc.get('source', '?')}; new: {new_doc.get('source', '?')}")
    if paired:
        cmp.notes += new_doc.get("time_notes", [])
    return cmp


def _write_outputs(cmp, args, base_doc, new_doc) -> None:
    from reports.compare import comparison_dict, junit_text, markdown_text
    md = markdown_text(cmp)
    summary = os.environ.get("GITHUB_STEP_SUMMARY")
    try:
        if getattr(args, "markdown", None):
            Path(args.markdown).write_text(md, encoding="utf-8")
        if summary:                       # (GitHub Actions: the job's summary page, appended to)
            with open(summary, "a", encoding="utf-8") as f:
                f.write(md)
        if getattr(args, "compare_junit", None):
            Path(args.compare_junit).write_text(junit_text(cmp), encoding="utf-8")
        if getattr(args, "json", None) and getattr(args, "func", None) is cmd_compare:
            Path(args.json).write_text(json.dumps(comparison_dict(cmp, base_doc, new_doc), indent=2, allow_nan=False))
    except OSError as e:
        raise FurnaceError(f"cannot write the comparison: {e}") from None


def plan_against_baseline(plan, base_doc: dict, alpha: float, target: float):
    """The new run's cases planned so that each bias difference with the baseline can be seen at
    the target: the difference's standard error combines both sides', so the new side aims at
    sqrt(target^2 - (k se_base)^2) (k: the detectable bias per standard error at the comparison's
    Holm threshold, three measures a case). Returns (plan, notes); a baseline too imprecise for the
    target leaves the case at a quarter of it and says so."""
    from dataclasses import replace

    from harness.compare import load_stats
    from harness.stats.power import detectable_bias
    base, _ = load_stats(base_doc)
    by_scene: dict = {}
    for k, v in base.items():
        by_scene.setdefault((v["scene"], v["size"]), []).append(k)
    a = alpha / max(3 * len(plan.cases), 1)
    cases, notes = [], []
    for c in plan.cases:
        k = c.name if c.name in base else (by_scene.get((c.scene, c.size), [None])[0]
                                           if len(by_scene.get((c.scene, c.size), [])) == 1 else None)
        errs = base[k]["errors"] if k is not None else None
        if not errs or len(errs) < 2:
            cases.append(c)
            continue
        import numpy as np
        k0 = base[k].get("spread_batches") or len(errs)    # (a Stein side: the spread its comparison reads)
        se_b = float(np.std(errs[:max(2, k0)], ddof=1) / np.sqrt(len(errs)))
        det_b = detectable_bias(se_b, None, a)
        room = target * target - det_b * det_b
        if room <= (0.25 * target) ** 2:
            notes.append(f"{c.name}: the baseline alone could detect {det_b:.3g}, not much below the target {target:g}; "
                         f"the new side aims at {0.25 * target:.3g} and the bias comparison may stay inconclusive "
                         "(save a baseline from a run with a smaller --target-bias)")
            cases.append(replace(c, target=0.25 * target))
        else:
            cases.append(replace(c, target=float(np.sqrt(room))))
    return type(plan)(cases, plan.pairs, plan.comparisons), notes


def compare_with_baseline(verdict_result: dict, args) -> int:
    """``furnace validate --baseline FILE``: the new run against the file; prints the comparison,
    writes its outputs and returns its exit code (0 nothing worse, 1 worse, 3 inconclusive)."""
    from reports.compare import print_comparison
    from reports.compare import comparison_dict
    base_doc = load_side(args.baseline, args.store)
    new_doc = {**verdict_result, "source": f"this run ({verdict_result.get('run_id')})"}
    cmp = run_comparison(base_doc, new_doc, args)
    _write_outputs(cmp, args, base_doc, new_doc)
    record = comparison_dict(cmp, base_doc, new_doc)
    _store(args, record, cmp)
    if getattr(args, "report", None):            # the run's report again, with the comparison's section
        from reports.html import write_report
        write_report([verdict_result, record], args.report)
    print_comparison(cmp)
    return cmp.exit_code


def cmd_compare(args) -> int:
    from reports.compare import print_comparison
    T.check_outputs(files=(("--json", args.json), ("--markdown", args.markdown), ("--compare-junit", args.compare_junit)),
                    dirs=(("--report", args.report),))
    paired = args.render is not None
    if paired:
        if args.base or args.new:
            raise FurnaceError("compare: give two runs or --render BASE_SPEC NEW_SPEC, not both")
        base_doc, new_doc = _render_interleaved(args)
    else:
        for flag, v in (("--scenes", args.scenes),):
            if v:
                raise FurnaceError(f"compare: {flag} applies to --render")
        base_doc, new_doc = load_side(args.base, args.store), load_side(args.new, args.store)
    cmp = run_comparison(base_doc, new_doc, args, paired=paired)
    _write_outputs(cmp, args, base_doc, new_doc)
    from reports.compare import comparison_dict
    record = comparison_dict(cmp, base_doc, new_doc)
    from_store = paired or args.store is not None or any(not Path(x).is_file() for x in (args.base, args.new))
    if from_store:                       # (a comparison of two files alone leaves no store behind)
        _store(args, record, cmp)
    if args.report:
        from reports.html import write_report
        path = write_report([record], args.report)
        print(f"report: {path}")
    print_comparison(cmp)
    return cmp.exit_code


def _store(args, record: dict, cmp) -> None:
    """The comparison as a run of the store (command "compare"): ``furnace report`` shows the latest."""
    from harness.lifecycle import RunLifecycle
    from harness.store import RunStore
    life = RunLifecycle(RunStore(args.store), "compare", {"base": record["sources"]["base"],
                                                          "new": record["sources"]["new"], "created": record["created"]})
    with life.running() as rid:
        record["run_id"] = rid
    life.finish(record, cmp.exit_code, cmp.counts())


def cmd_baseline_save(args) -> int:
    from harness.compare import baseline
    T.check_outputs(files=(("--output", args.output),))
    doc = load_side(args.run, args.store)
    b = baseline(doc)
    text = json.dumps(b, indent=1, sort_keys=True, allow_nan=False) + "\n"
    try:
        Path(args.output).write_text(text, encoding="utf-8")
    except OSError as e:
        raise FurnaceError(f"cannot write {args.output}: {e}") from None
    print(f"baseline of {doc.get('source')}: {len(b['cases'])} cases, {len(text) // 1024 + 1} kB -> {args.output}")
    return EXIT_CODES["pass"]


def _render_interleaved(args) -> tuple[dict, dict]:
    """Both renderers on the scenes in one run, each case's plan the larger of the two (so that the
    batches pair up), their batches interleaved: paired time per sample; then timing pairs until a
    slowdown of twice the time tolerance would be worse with 99% power."""
    from harness.bench import machine
    from harness.lifecycle import RunLifecycle
    from harness.renderers.spec import RendererSpec
    from harness.store import RunStore
    from harness.suite import Settings, build_cases, run_suite
    from reports.console import ProgressBar
    specs = [RendererSpec.parse(t) for t in args.render]
    if specs[0].text == specs[1].text:
        raise FurnaceError("compare --render: the two renderer specs are the same")
    # each side planned for target / sqrt(2): the two-sample difference carries both sides' variances
    side_target = args.target_bias / math.sqrt(2.0)
    plans = [build_cases(Settings(command="validate", renderer=s, scenes=tuple(args.scenes) if args.scenes else None,
                                  alpha=args.alpha, target_bias=side_target, profile=args.profile,
                                  seed=args.seed)) for s in specs]
    cases = plans[0].cases + plans[1].cases
    ties = [(a, b) for a in plans[0].cases for b in plans[1].cases if a.scene == b.scene and a.size == b.size]
    settings = Settings(command="validate", renderer=specs[1], scenes=tuple(args.scenes) if args.scenes else None,
                        alpha=args.alpha, target_bias=side_target, profile=args.profile, seed=args.seed)
    store = RunStore(args.store)
    life = RunLifecycle(store, "compare-render", {"render": [s.text for s in specs], **settings.key()})
    with life.running() as run_id:
        # the time promise at the comparison's strictest Holm threshold (three measures a case, at most)
        a = args.alpha / max(3 * len(ties), 1)
        verdict = run_suite(cases, settings=settings, store=store, run_id=run_id, workers=args.workers,
                            observer=None if args.no_progress else ProgressBar(), ties=ties, interleave=True,
                            time_pairs=(a, args.time_tolerance))
    from reports.record import verdict_dict
    m = machine()
    stats = verdict.stats
    sides = []
    for plan in plans:
        names = {c.name for c in plan.cases}
        sides.append({"format": "furnace-verdict/1", "machine": m, "run_id": run_id,
                      "case_stats": {k: v for k, v in stats.items() if k in names},
                      "source": f"{plan.cases[0].spec.text if plan.cases else '?'} in run {run_id}",
                      "time_notes": [n for n in verdict.notes if "timing pairs" in n or "time ratio" in n]})
    life.finish({"format": "furnace-verdict/1", "command": "compare-render", **verdict_dict(verdict), "machine": m},
                verdict.exit_code, verdict.counts())
    return sides[0], sides[1]
