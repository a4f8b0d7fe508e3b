"""``furnace suite``, ``furnace runs`` and ``furnace validate``."""
from __future__ import annotations

import argparse
import json
import math
import time

from .errors import FurnaceError


def _alpha(s):
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"alpha must be a number in (0, 0.5], got {s!r}") from None
    if not (0 < v <= 0.5):
        raise argparse.ArgumentTypeError(f"alpha must be in (0, 0.5], got {s!r}")
    return v


def _positive_float(name):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number > 0, got {s!r}") from None
        if not (v > 0 and math.isfinite(v)):
            raise argparse.ArgumentTypeError(f"{name} must be a number > 0, got {s!r}")
        return v
    return conv


def _nonneg_float(s):
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"tolerance must be a number >= 0, got {s!r}") from None
    if not (v >= 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"tolerance must be a number >= 0, got {s!r}")
    return v


def _common(sp, positive_int):
    sp.add_argument("--scenes", nargs="+", metavar="SCENE", help="catalogue scenes (default: all)")
    sp.add_argument("--alpha", type=_alpha, default=0.01, help="family-wise false-positive rate (default 0.01)")
    sp.add_argument("--target-bias", type=_positive_float("target-bias"), default=0.01,
                    help="relative bias each verdict should detect with 99%% power (default 0.01)")
    sp.add_argument("--tolerance", type=_nonneg_float, default=0.0,
                    help="practical tolerance: test |relative bias| > TOL instead of bias != 0 (default 0)")
    sp.add_argument("--profile", choices=["quick", "full"], default="quick")
    sp.add_argument("--json", metavar="PATH", help="write every CheckResult as JSON")
    sp.add_argument("--junit", metavar="PATH", help="write JUnit XML")
    sp.add_argument("--seed", type=int, default=0, help="run seed (default 0: reproducible)")
    sp.add_argument("--workers", type=positive_int, default=None, help="processes (default: all cores)")
    sp.add_argument("--store", metavar="DIR", default=None, help="run store (default .furnace or $FURNACE_HOME)")
    sp.add_argument("--resume", nargs="?", const="latest", default=None, metavar="RUN_ID",
                    help="reuse a stored run's finished batches (default: the latest with the same settings)")
    sp.add_argument("--no-progress", action="store_true")


def add_suite_commands(sub, positive_int):
    sp = sub.add_parser("suite", help="run the suite and print a verdict")
    sp.add_argument("--renderer", default=None,
                    help="renderer spec (default: the reference tracer's own suite); e.g. reference:mis-power, "
                         "mitsuba, 'cmd:TEMPLATE', python:module:function")
    sp.add_argument("--estimators", nargs="+", metavar="VARIANT",
                    help="reference variants to run, each optionally with options: "
                         "'mis-power?dtype=float32&kernel=general'")
    _common(sp, positive_int)
    sp.set_defaults(func=cmd_suite)
    sp = sub.add_parser("runs", help="list stored runs")
    sp.add_argument("--store", default=None)
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=cmd_runs)
    try:
        from .validate import add_validate
    except ImportError:  # pragma: no cover
        return
    add_validate(sub, positive_int, _common)


def _check_names(args):
    import analytic_scenes as A
    from estimators import get_variant, UnknownVariantError
    for s in args.scenes or []:
        try:
            A.get(s)
        except A.UnknownSceneError as e:
            raise FurnaceError(str(e)) from None
    for v in getattr(args, "estimators", None) or []:
        if "?" in v:                             # variant?key=value: options checked with the variant
            from .renderers import make_renderer
            make_renderer(f"reference:{v}")
            continue
        try:
            get_variant(v)
        except UnknownVariantError as e:
            raise FurnaceError(str(e)) from None


def execute(args, cases, pairs, command: str, config: dict, title: str, comparisons=()) -> int:
    from .store import RunStore
    from .suite import run_suite
    from reports.verdict import print_verdict, write_json, write_junit
    if not cases and not pairs:
        raise FurnaceError("nothing to run: no case matches the chosen scenes and estimators")
    store = RunStore(args.store)
    run_id = None
    if args.resume:
        if args.resume == "latest":
            run_id = store.find_resumable(command, config)
            if run_id is None:
                raise FurnaceError("--resume: no stored run with the same settings; run without --resume first")
        else:
            if store.run_config(args.resume) is None:
                raise FurnaceError(f"--resume: no stored run {args.resume!r} (see 'furnace runs')")
            if store.run_config(args.resume) != config:
                raise FurnaceError(f"--resume: run {args.resume!r} was made with other settings")
            run_id = args.resume
    if run_id is None:
        run_id = store.create_run(command, config)
    try:
        verdict = run_suite(cases, pairs, comparisons, alpha=args.alpha, target_bias=args.target_bias, profile=args.profile,
                            store=store, run_id=run_id, run_seed=args.seed, workers=args.workers,
                            tolerance=args.tolerance, progress=not args.no_progress,
                            diagnostics_dir=store.root / "diagnostics" / run_id)
    except KeyboardInterrupt:
        store.finish_run(run_id, "interrupted")
        raise FurnaceError(f"interrupted; finished batches are stored: resume with --resume {run_id}", 130) from None
    store.finish_run(run_id, "passed" if verdict.passed else "failed", verdict.counts())
    print_verdict(verdict, title=title)
    try:
        if args.json:
            write_json(verdict, args.json)
        if args.junit:
            write_junit(verdict, args.junit)
    except OSError as e:
        raise FurnaceError(f"cannot write report: {e}") from None
    return 0 if verdict.passed else 1


def cmd_suite(args) -> int:
    from .suite import build_suite
    _check_names(args)
    if args.renderer is not None:
        from .renderers import make_renderer
        make_renderer(args.renderer)             # a bad spec fails here, in one line
    cases, pairs = build_suite(args.renderer, scenes=args.scenes, estimators=args.estimators, profile=args.profile)
    if args.renderer and args.estimators:
        raise FurnaceError("--estimators applies to the reference tracer only; drop --renderer or --estimators")
    config = {"renderer": args.renderer, "scenes": args.scenes, "estimators": args.estimators,
              "alpha": args.alpha, "target_bias": args.target_bias, "tolerance": args.tolerance,
              "profile": args.profile, "seed": args.seed}
    return execute(args, cases, pairs, "suite", config, "furnace suite")


def cmd_runs(args) -> int:
    from .store import RunStore
    runs = RunStore(args.store).runs()
    if args.json:
        print(json.dumps(runs, indent=2))
        return 0
    from reports.console import table
    table("stored runs", ["run", "created", "command", "status", "batches", "render s", "verdict"],
          [[r["run_id"], time.strftime("%Y-%m-%d %H:%M", time.localtime(r["created"])), r["command"], r["status"],
            r["batches"], f"{r['render_seconds']:.1f}", r["verdict"] or ""] for r in runs])
    return 0
