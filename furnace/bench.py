"""``furnace bench`` (run time against error) and ``furnace report`` (the HTML report)."""
from __future__ import annotations

from harness.errors import EXIT_CODES, FurnaceError
from harness.renderers.spec import RendererSpec

from . import args as T


def add_commands(sub):
    sp = sub.add_parser("bench", help="run time against error: efficiency, time to 1%% and 0.1%%, ranking",
                        description="Times every estimator (ours and Mitsuba's, or the renderers given) on the "
                                    "catalogue scenes in interleaved rounds and says which reaches a given error "
                                    "soonest. Definitions: harness/bench/analysis.py and the README.")
    sp.add_argument("--renderer", action="append", default=None, metavar="SPEC",
                    help="a contestant (repeatable): reference:VARIANT, mitsuba:path, 'cmd:TEMPLATE', "
                         "python:module:function (default: our five classic estimators and Mitsuba's path and "
                         "direct)")
    sp.add_argument("--estimators", nargs="+", metavar="VARIANT", help="our estimators to add as contestants")
    sp.add_argument("--scenes", nargs="+", metavar="SCENE", help="catalogue scenes (default: all)")
    sp.add_argument("--budget", type=T.positive_float("budget"), default=90.0,
                    help="seconds of timed rendering shared by all contestants (default 90: about two minutes "
                         "in all on 2 cores)")
    sp.add_argument("--rounds", type=T.int_at_least("rounds", 3), default=8,
                    help="interleaved rounds (default 8; at least 3)")
    sp.add_argument("--spp", type=T.int_at_least("spp", 4), default=None,
                    help="a fixed top rung of the spp ladder instead of one sized from the budget (the renders "
                         "then depend on the seed alone: reproducible numbers but timing)")
    sp.add_argument("--measure-cap", type=T.nonneg_float, default=1.0, metavar="SECONDS",
                    help="a contestant's ladder reaches the spp where its relative RMSE is 1%% (so its time to 1%% "
                         "is measured, not extrapolated) where one render there takes at most SECONDS (default 1; "
                         "0: the budget alone sizes the ladders)")
    sp.add_argument("--size", type=T.int_range("size", 4, 1024), default=16,
                    help="image width and height, 4 to 1024 (default 16: the relative RMSE is per pixel, so a "
                         "smaller image reaches 1%% sooner and more contestants' times to it are measured)")
    sp.add_argument("--alpha", type=T.alpha, default=0.01, help="significance of the ranking and bias tests")
    sp.add_argument("--seed", type=T.seed, default=0, help="an integer >= 0 (default 0)")
    sp.add_argument("--workers", type=T.positive_int, default=None, help="processes for our tracer (default: all cores)")
    sp.add_argument("--no-mitsuba", action="store_true", help="leave Mitsuba out of the default contestants")
    sp.add_argument("--json", metavar="PATH", help="write the numbers as JSON")
    sp.add_argument("--report", metavar="DIR", help="write the HTML report (with this bench) to DIR")
    sp.add_argument("--store", metavar="DIR", default=None, help="run store (default .furnace or $FURNACE_HOME)")
    sp.add_argument("--no-progress", action="store_true")
    sp.set_defaults(func=cmd_bench)
    sp = sub.add_parser("report", help="write the HTML report of stored runs",
                        description="One self-contained HTML file (images embedded) and the PNG plots beside it, "
                                    "from stored suite, validate and bench runs.")
    sp.add_argument("runs", nargs="*", metavar="RUN_ID",
                    help="stored runs (default: the latest suite or validate run, the latest bench and the latest "
                         "stress run)")
    sp.add_argument("-o", "--output", required=True, metavar="DIR")
    sp.add_argument("--store", metavar="DIR", default=None)
    sp.add_argument("--cases", nargs="+", metavar="PATTERN", default=None,
                    help="cases whose images to show besides the failing ones (substring match; default: "
                         "the first case of each scene)")
    sp.set_defaults(func=cmd_report)


def _specs(args):
    out = []
    for text in args.renderer or []:
        spec = RendererSpec.parse(text)
        from harness.renderers import make_renderer
        make_renderer(spec)                         # a bad spec fails here, in one line
        out.append(spec)
    for v in args.estimators or []:
        spec = RendererSpec.parse(v if v.startswith("reference:") else f"reference:{v}")
        spec.config()
        out.append(spec)
    return tuple(out) or None


def cmd_bench(args) -> int:
    from harness.bench import BenchSettings, run_bench
    from harness.lifecycle import RunLifecycle
    from harness.store import RunStore
    from reports.bench import print_bench, write_bench_json
    from reports.console import ProgressBar
    settings = BenchSettings(scenes=tuple(args.scenes) if args.scenes else None, specs=_specs(args),
                             budget=args.budget, rounds=args.rounds, size=args.size, seed=args.seed,
                             alpha=args.alpha, mitsuba=not args.no_mitsuba, workers=args.workers,
                             spp=args.spp, measure_cap=args.measure_cap)
    T.check_outputs(files=(("--json", args.json),), dirs=(("--report", args.report),))
    life = RunLifecycle(RunStore(args.store), "bench", settings.to_dict(), resumable=False)
    with life.running() as run_id:
        result = run_bench(settings, observer=None if args.no_progress else ProgressBar())
    result["run_id"] = run_id
    failed = [r for s in result["scenes"] for r in s["contestants"] if r.get("error")]
    from reports.verdict import clean
    life.finish(clean(result), EXIT_CODES["fail"] if failed else EXIT_CODES["pass"],
                {"contestants": sum(len(s["contestants"]) for s in result["scenes"]), "failed": len(failed)})
    try:                                 # files first: a closed pipe on stdout loses nothing
        if args.json:
            write_bench_json(result, args.json)
    except OSError as e:
        raise FurnaceError(f"cannot write {args.json}: {e.strerror}") from None
    if args.report:
        write_report_of(life.store, [run_id] + _latest(life.store, ("suite", "validate")), args.report, None)
    print_bench(result)
    return EXIT_CODES["fail"] if failed else EXIT_CODES["pass"]


def _latest(store, commands) -> list:
    rid = store.latest(commands)
    return [rid] if rid else []


def write_report_of(store, run_ids, out, cases=None) -> None:
    from reports.html import write_report
    results = [store.load_result(r) for r in run_ids]
    try:
        path = write_report(results, out, store=store, cases=cases)
    except OSError as e:
        raise FurnaceError(f"cannot write the report to {out}: {e.strerror}") from None
    except (KeyError, TypeError, AttributeError, ValueError, IndexError) as e:
        # a stored result whose structure is not what furnace wrote (edited, truncated by hand)
        raise FurnaceError(f"a stored result of {', '.join(run_ids)} is not as furnace writes it "
                           f"({type(e).__name__}: {e}); re-run it, or leave it out of the report") from None
    print(f"report: {path}")


def cmd_report(args) -> int:
    from harness.store import RunStore
    T.check_outputs(dirs=(("-o", args.output),))
    store = RunStore(args.store, create=False)
    ids = list(args.runs) or (_latest(store, ("suite", "validate")) + _latest(store, ("bench",))
                              + _latest(store, ("stress",)) + _latest(store, ("diagnose",))
                              + _latest(store, ("compare",)))
    if not ids:
        raise FurnaceError("no stored run with a result: run 'furnace suite', 'furnace bench', 'furnace stress' or "
                           "'furnace diagnose' first")
    write_report_of(store, ids, args.output, args.cases)
    return 0
