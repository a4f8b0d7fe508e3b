"""``furnace suite``, ``furnace validate`` and ``furnace runs``.

The command line is parsed here into a :class:`~harness.suite.Settings` (the
run's input and resume key) and a :class:`~harness.renderers.spec.RendererSpec`; the
cases come from the one builder, ``harness.suite.build_cases``.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from harness.errors import FurnaceError
from harness.renderers import ADAPTERS
from harness.renderers.spec import RendererSpec

from . import args as T


def _common(sp):
    _common_run_args(sp)
    sp.add_argument("--baseline", metavar="FILE", default=None,
                    help="compare this run with a baseline (furnace baseline save) or a stored run: same, better, "
                         "worse, inconclusive per case; the exit status is the comparison's (1: something worse)")
    from .compare import add_compare_options
    add_compare_options(sp, sides=False)
    sp.add_argument("--plan", action="store_true",
                    help="render the pilots only and print each case's plan (batches x spp, the check that sets "
                         "the spp, predicted seconds, samples over the information limit) and the total; no run is "
                         "stored (with --json: the plan as JSON)")
    sp.add_argument("--budget", type=T.positive_float("budget"), default=None, metavar="SECONDS",
                    help="fit the run into SECONDS of wall time: after the pilots, say which cases the budget can "
                         "verify at the target (cheapest first) and leave the rest out whole, each a SKIP row with "
                         "what it would need; no case gets fewer samples than its plan (with --plan: the same choice, "
                         "printed)")
    sp.add_argument("--consistent", action="store_true",
                    help="the renderer's estimator is consistent, not unbiased (progressive photon mapping, "
                         "Metropolis, a clamp that rises with N): judge whether its bias vanishes as N grows (a "
                         "ladder of 4 sample counts, 4x apart: UNBIASED, CONSISTENT with its rate, INCONSISTENT)")


def _common_run_args(sp, scenes: bool = True):
    """The arguments of every command that runs cases through the suite."""
    if scenes:
        sp.add_argument("--scenes", nargs="+", metavar="SCENE", help="catalogue scenes (default: all, or none "
                                                                     "with --scene-file)")
        sp.add_argument("--scene-file", nargs="+", metavar="JSON", default=None,
                        help="your own scenes (the JSON of 'furnace export --format json', edited): no closed "
                             "form, so judged by the two-sample test against a second renderer (--against)")
    sp.add_argument("--alpha", type=T.alpha, default=0.01, help="family-wise false-positive rate (default 0.01)")
    sp.add_argument("--target-bias", type=T.positive_float("target-bias"), default=0.01,
                    help="relative bias each verdict should detect with 99%% power (default 0.01)")
    sp.add_argument("--tolerance", type=T.nonneg_float, default=0.0,
                    help="practical tolerance: test |relative bias| > TOL instead of bias != 0 (default 0)")
    sp.add_argument("--profile", choices=["quick", "full", "stress"], default="quick")
    sp.add_argument("--json", metavar="PATH", help="write every CheckResult as JSON")
    sp.add_argument("--junit", metavar="PATH", help="write JUnit XML")
    sp.add_argument("--seed", type=T.seed, default=0, help="run seed, an integer >= 0 (default 0: reproducible)")
    sp.add_argument("--workers", type=T.positive_int, default=None, help="processes (default: all cores)")
    sp.add_argument("--executor", choices=["local", "dask"], default="local",
                    help="where batches render: local processes (default) or a Dask cluster (pip install -e "
                         "'.[dask]'); the same seeds give the same batches on either")
    sp.add_argument("--scheduler", metavar="ADDRESS", default=None,
                    help="--executor dask: a running scheduler (tcp://host:8786); default: a LocalCluster "
                         "with --workers workers")
    sp.add_argument("--store", metavar="DIR", default=None, help="run store (default .furnace or $FURNACE_HOME)")
    sp.add_argument("--resume", nargs="?", const="latest", default=None, metavar="RUN_ID",
                    help="reuse a stored run's finished batches (default: the latest with the same settings)")
    sp.add_argument("--no-progress", action="store_true")
    sp.add_argument("--verbose", action="store_true", help="print every row (default: one line per case, then "
                                                           "every row that did not pass)")
    sp.add_argument("--name", default=None, help="the renderer's short name in case names (default: derived from "
                                                 "the spec; a cmd: renderer shows as cmd:PROGRAM)")
    sp.add_argument("--report", metavar="DIR", default=None, help="also write the HTML report of this run to DIR")
    sp.add_argument("--scene-format", choices=["mitsuba-xml", "json"], default=None,
                    help="scene file handed to a cmd: renderer (default mitsuba-xml)")
    sp.add_argument("--timeout", type=T.positive_float("timeout"), default=None,
                    help="seconds per render of a cmd: or Cycles renderer before it counts as hung (default 600)")
    sp.add_argument("--independent-pixels", action="store_true",
                    help="a cmd: or python: renderer guarantees independent pixels: combine per-pixel tests")
    sp.add_argument("--pixel-filter", metavar="FILTER", default=None,
                    help="the renderer's pixel filter: box (default), tent:R, gaussian:STDDEV[,RADIUS], "
                         "blackman-harris:WIDTH, mitchell:B,C[,RADIUS], each with @open for a support not cut by "
                         "the film; references become the filter-weighted pixel measurement (Mitsuba's default "
                         "is gaussian:0.5, pbrt-v4's gaussian:0.5,1.5@open, Cycles' blackman-harris:1.5)")
    sp.add_argument("--planted-gain", type=T.positive_float("planted-gain"), default=None, metavar="G",
                    help="test aid: multiply every image of the renderer by G (a planted bias of G - 1, to "
                         "measure what the checks detect)")


def add_commands(sub):
    sp = sub.add_parser("suite", help="run the suite and print a verdict")
    sp.add_argument("--renderer", default=None,
                    help="renderer spec (default: the reference tracer's own suite); e.g. reference:mis-power, "
                         "mitsuba, 'cmd:TEMPLATE', python:module:function")
    sp.add_argument("--estimators", nargs="+", metavar="VARIANT",
                    help="reference variants to run, each optionally with options: "
                         "'mis-power?dtype=float32&kernel=general'")
    _common(sp)
    sp.set_defaults(func=cmd_suite)
    sp = sub.add_parser("runs", help="list stored runs")
    sp.add_argument("--store", default=None)
    sp.add_argument("--json", action="store_true")
    sp.add_argument("--rebuild-index", action="store_true",
                    help="rebuild the store's index from its run and batch files (after the index was damaged)")
    sp.set_defaults(func=cmd_runs)
    sp = sub.add_parser("validate", help="validate another renderer against the closed forms")
    sp.add_argument("--renderer", required=True,
                    help="mitsuba | mitsuba:direct | 'cmd:TEMPLATE' | python:module:function | reference:VARIANT")
    sp.add_argument("--integrator", choices=["path", "direct", "ptracer"], default=None,
                    help="Mitsuba integrator (shorthand for --renderer mitsuba:INTEGRATOR)")
    sp.add_argument("--emitter-samples", type=T.positive_int, default=None, help="Mitsuba direct: emitter samples")
    sp.add_argument("--bsdf-samples", type=int, default=None, help="Mitsuba direct: BSDF samples (0 allowed)")
    sp.add_argument("--mitsuba-variant", choices=["auto", "llvm_ad_rgb", "scalar_rgb"], default=None)
    sp.add_argument("--against", choices=["closed-form", "reference", "mitsuba"], default="closed-form",
                    help="closed-form (default); reference or mitsuba: also a two-sample test against our tracer "
                         "(mis-power) or Mitsuba's path tracer, the only test of a --scene-file scene (whose "
                         "default second renderer is ours)")
    _common(sp)
    sp.set_defaults(func=cmd_validate)


RENDERER_OPTIONS = {"name": "--name", "planted_gain": "--planted-gain", "pixel_filter": "--pixel-filter",
                    "timeout": "--timeout", "scene_format": "--scene-format", "independent_pixels": "--independent-pixels",
                    "integrator": "--integrator", "emitter_samples": "--emitter-samples", "bsdf_samples": "--bsdf-samples",
                    "mitsuba_variant": "--mitsuba-variant", "consistent": "--consistent"}
"""Options that say something about the renderer under test: refused without one (they would do nothing)."""


def _given(args, dest: str) -> bool:
    v = getattr(args, dest, None)
    return v is not None and v is not False


def renderer_spec(args) -> RendererSpec | None:
    """The renderer spec of the command line, parsed once: Mitsuba's shorthands become
    options of a ``mitsuba:INTEGRATOR`` spec; cmd: options travel in the spec's fields. An option
    that would do nothing for this renderer (or without one) is refused, naming it."""
    text = getattr(args, "renderer", None)
    if text is None:
        given = [flag for dest, flag in RENDERER_OPTIONS.items() if _given(args, dest)]
        if given:
            raise FurnaceError(f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to the renderer under "
                               "test: give --renderer (our own estimators are --estimators)")
        return None
    spec = RendererSpec.parse(text, display=getattr(args, "name", None), scene_format=args.scene_format,
                              timeout=args.timeout,
                              independent_pixels=True if args.independent_pixels else None, gain=args.planted_gain,
                              pixel_filter=getattr(args, "pixel_filter", None))
    adapter = spec.adapter
    for dest, flag in (("timeout", "--timeout"), ("scene_format", "--scene-format")):
        if _given(args, dest) and dest not in adapter.run_options:
            names = [a.usage for a in ADAPTERS.values() if dest in a.run_options]
            takers = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
            raise FurnaceError(f"{flag} applies to {takers} renderers, not {spec.display}")
    if args.independent_pixels and adapter.capabilities.independent_pixels is not None:
        raise FurnaceError(f"--independent-pixels: {spec.display}'s pixels are "
                           f"{'independent' if adapter.capabilities.independent_pixels else 'not independent'} by its "
                           "adapter, not by declaration")
    if getattr(args, "estimators", None):
        raise FurnaceError("--estimators names our tracer's estimators for a run without --renderer; with --renderer "
                           f"{text!r} it would do nothing (drop one)")
    spec = adapter.with_shorthands(spec, integrator=getattr(args, "integrator", None),
                                   emitter_samples=getattr(args, "emitter_samples", None),
                                   bsdf_samples=getattr(args, "bsdf_samples", None),
                                   variant=getattr(args, "mitsuba_variant", None))
    from harness.renderers import make_renderer
    make_renderer(spec)                           # a bad spec or option fails here, in one line
    return spec


@dataclass(frozen=True)
class RunOptions:
    """How a run is carried out and where its outputs go: nothing here changes a result."""
    store: str | None = None
    resume: str | None = None        # a run id, or 'latest' (the newest with the same settings)
    workers: int | None = None
    progress: bool = True
    json: str | None = None
    junit: str | None = None
    verbose: bool = False
    report: str | None = None
    executor: str = "local"
    scheduler: str | None = None
    baseline: str | None = None      # compare the run with this baseline (furnace validate --baseline)
    compare_args: object = None      # the comparison's options (the parsed command line)
    budget: float | None = None      # --budget: which cases render (never how one is judged)

    def make_executor(self):
        """None (the local pool) or a started :class:`harness.dask.DaskExecutor`."""
        if self.executor != "dask":
            if self.scheduler:
                raise FurnaceError("--scheduler applies to --executor dask")
            return None
        from harness.dask import DaskExecutor
        return DaskExecutor(self.scheduler, workers=self.workers)


def options_from_args(args) -> RunOptions:
    return RunOptions(args.store, args.resume, args.workers, not args.no_progress, args.json, args.junit,
                      args.verbose, args.report, getattr(args, "executor", "local"), getattr(args, "scheduler", None),
                      getattr(args, "baseline", None), args, getattr(args, "budget", None))


def scenes_from_args(args):
    """The --scenes, with the --scene-file scenes registered and added (``user:<file stem>``)."""
    files = getattr(args, "scene_file", None)
    if not files:
        return args.scenes
    import analytic_scenes as A
    users = []
    for f in files:
        try:
            users.append(A.load_scene_file(f))
        except A.SceneError as e:
            raise FurnaceError(f"--scene-file {e}") from None
    return tuple(args.scenes or ()) + tuple(dict.fromkeys(users))


def settings_from_args(args, command: str):
    from harness.suite import Settings
    return Settings(command=command, renderer=renderer_spec(args), scenes=scenes_from_args(args),
                    estimators=getattr(args, "estimators", None), against=getattr(args, "against", "closed-form"),
                    alpha=args.alpha, target_bias=args.target_bias, tolerance=args.tolerance, profile=args.profile,
                    seed=args.seed, consistent=bool(getattr(args, "consistent", False)))


def execute(opts: RunOptions, settings, title: str, plan=None, extra=None) -> int:
    """Run ``plan`` (default: the cases ``build_cases`` makes of ``settings``), store, print and
    write the verdict. ``extra(verdict) -> (key, data, printer)`` adds a command's own summary
    (stored under ``key``, printed by ``printer(data)`` after the verdict)."""
    from harness.lifecycle import RunLifecycle
    from harness.store import RunStore
    from harness.suite import build_cases, run_suite
    from reports.console import ProgressBar
    from reports.verdict import print_verdict, write_json, write_junit
    ca = opts.compare_args
    T.check_outputs(files=(("--json", opts.json), ("--junit", opts.junit),
                           ("--markdown", getattr(ca, "markdown", None)),
                           ("--compare-junit", getattr(ca, "compare_junit", None))), dirs=(("--report", opts.report),))
    if opts.baseline is None:
        given = [f for f, d in (("--markdown", "markdown"), ("--compare-junit", "compare_junit"),
                                ("--compare-time", "compare_time"), ("--ignore-time", "ignore_time"))
                 if getattr(ca, d, None)]
        if given:
            raise FurnaceError(f"{', '.join(given)} applies to a comparison: give --baseline FILE")
    plan = plan if plan is not None else build_cases(settings)
    plan_notes = []
    if opts.baseline is not None:
        from .compare import load_side, plan_against_baseline
        base_doc = load_side(opts.baseline, opts.store)   # (a missing or unreadable baseline fails before rendering)
        plan, plan_notes = plan_against_baseline(plan, base_doc, settings.alpha, settings.tolerance or settings.target_bias)
    if not plan:
        raise FurnaceError("nothing to run: no case matches the chosen scenes and estimators")
    if getattr(ca, "plan", False):
        return _print_plan(opts, settings, plan, title)
    life = RunLifecycle(RunStore(opts.store), settings.command, settings.key())
    life.resume(opts.resume)
    executor = opts.make_executor()           # (a Dask that cannot start fails before the run exists)
    try:
        with life.running() as run_id:
            verdict = run_suite(plan.cases, plan.pairs, plan.comparisons, settings=settings, store=life.store,
                                run_id=run_id, workers=opts.workers, observer=ProgressBar() if opts.progress else None,
                                diagnostics_dir=life.store.diagnostics_dir(run_id), executor=executor,
                                budget=opts.budget, announce=_announce)
            # (inside the run: an interrupt while the probe renders leaves the run resumable)
            repro = _probe(settings, plan, verdict)
    finally:
        if executor is not None:
            executor.close()
    if executor is not None:
        verdict.notes.append(f"batches rendered on {executor.description}")
    verdict.notes.extend(plan_notes)
    if repro is not None:
        verdict.notes.append(f"{settings.renderer.display}: {_repro_text(repro)} (probe)")
    result = {**stored_result(verdict, settings, plan, title), "reproducibility": repro}
    printer, own = None, None
    if extra is not None:
        key, data, printer = extra(verdict)
        result[key] = data
        own = {key: data}
    from reports.verdict import clean
    life.finish(clean(result), verdict.exit_code, verdict.counts())
    try:                                 # files first: a closed pipe on stdout loses nothing
        if opts.json:
            write_json(verdict, opts.json, own)
        if opts.junit:
            write_junit(verdict, opts.junit)
    except OSError as e:
        raise FurnaceError(f"cannot write report: {e}") from None
    if opts.report:
        from .bench import write_report_of
        write_report_of(life.store, [life.run_id], opts.report)
    print_verdict(verdict, title=title, verbose=opts.verbose)
    if printer is not None:
        printer(result[key])
    if settings.command in ("suite", "validate"):
        _print_next_steps(verdict, plan, settings)
    if opts.baseline is not None:
        from .compare import compare_with_baseline
        return compare_with_baseline(clean(result), opts.compare_args)
    return verdict.exit_code


def _print_plan(opts: RunOptions, settings, plan, title: str) -> int:
    """``--plan``: the pilots rendered in a throwaway store, each case's plan printed; nothing stored."""
    import tempfile
    from harness.store import RunStore
    from harness.suite import plan_suite
    from reports.console import ProgressBar
    from reports.verdict import clean, plan_lines
    if opts.resume or opts.baseline or opts.junit or opts.report:
        given = [f for f, v in (("--resume", opts.resume), ("--baseline", opts.baseline), ("--junit", opts.junit),
                                ("--report", opts.report)) if v]
        raise FurnaceError(f"--plan renders no verdict: {', '.join(given)} does not apply")
    executor = opts.make_executor()
    try:
        with tempfile.TemporaryDirectory(prefix="furnace-plan-") as d:
            store = RunStore(d)
            rid = store.create_run(f"{settings.command} --plan", settings.key())
            out = plan_suite(plan.cases, plan.pairs, plan.comparisons, settings=settings, store=store, run_id=rid,
                             workers=opts.workers, observer=ProgressBar() if opts.progress else None, executor=executor,
                             budget=opts.budget)
    finally:
        if executor is not None:
            executor.close()
    if opts.json:
        try:
            Path(opts.json).write_text(json.dumps(clean({"format": "furnace-plan/1", **out}), indent=2, allow_nan=False))
        except OSError as e:
            raise FurnaceError(f"cannot write {opts.json}: {e}") from None
    for line in plan_lines(out, title=title):
        print(line)
    return 0


def _announce(choice: dict) -> None:
    """--budget's choice, printed before the main batches render."""
    from reports.verdict import budget_lines
    for line in budget_lines(choice):
        print(line, flush=True)


def _print_next_steps(verdict, plan, settings) -> None:
    """For each failing case with a closed form, the furnace diagnose command to run next."""
    import analytic_scenes as A
    from harness.diagnose import command_for
    failed = {r.case for r in verdict.rows if r.status == "FAIL"}
    seen = set()
    for c in plan.cases:
        if c.name in failed and c.key not in seen and A.get(c.scene).closed_form:
            seen.add(c.key)
            cmd = command_for(c.spec, c.scene, seed=settings.seed, target_bias=settings.target_bias,
                              alpha=settings.alpha, tolerance=settings.tolerance)
            print(f"next: {cmd}   # where {c.name}'s bias comes from")


def stored_result(verdict, settings, plan, title: str) -> dict:
    from harness.bench import machine
    from reports.record import stored_result as record
    return record(verdict, settings, plan, title, machine())


def _probe(settings, plan, verdict) -> dict | None:
    """Another renderer's reproducibility (``harness.runner.probe_reproducibility``): the first
    rendered case's first main batch rendered again, at its spp and seed, by two fresh adapters (a
    probe of what the run rendered, at the samples of two of its batches; it once rendered three
    images at 256 spp before the run, which for LuxCore's BIDIRCPU to depth 30 took 3.4x the whole
    run; for a run on Dask workers it compares a worker's image with this machine's, as a resume
    elsewhere would). Called inside the run's lifecycle (an interrupt here leaves the run
    resumable). None for our tracer (reproducible by construction), where no case rendered, or
    where the probe's render fails (a note says so, and the run's result is kept)."""
    if settings.renderer is None or settings.renderer.adapter.capabilities.reproducible != "probed":
        return None
    from harness.runner import probe_reproducibility
    import analytic_scenes as A
    c = next((c for c in plan.cases if c.name in verdict.data      # (rendered: not skipped, no failure)
              and c.spec.adapter.capabilities.reproducible == "probed"), None)
    if c is None:
        return None
    st = verdict.data[c.name][0]
    try:
        return probe_reproducibility(c.spec, A.get(c.scene).scene(c.size, c.size), st.spp, st.seeds[0], st.means[0])
    except Exception as e:          # (after the run's batches: a renderer's failure here must not lose them)
        verdict.notes.append(f"{settings.renderer.display}: the reproducibility probe failed, so it is not "
                             f"recorded ({type(e).__name__}: {e})")
        return None


def _repro_text(repro: dict) -> str:
    if repro["bit_identical"]:
        return (f"a main batch rendered again {repro['renders'] - 1} times with its seed ({repro['spp']} spp) agreed "
                "bit for bit with the run's (a probe, not a proof: thread scheduling can still differ)")
    return (f"NOT bit-for-bit reproducible for a seed (a main batch rendered again {repro['renders'] - 1} times at "
            f"{repro['spp']} spp: up to "
            f"{repro['pixels_differing']} pixels differ, by up to {repro['max_relative_difference']:.2g} of the image "
            "mean): a repeated or resumed run may not reproduce its verdict bit for bit")


def cmd_suite(args) -> int:
    return execute(options_from_args(args), settings_from_args(args, "suite"), "furnace suite")


def cmd_validate(args) -> int:
    settings = settings_from_args(args, "validate")
    spec = settings.renderer
    rc = execute(options_from_args(args), settings, f"furnace validate {spec.text}")
    note = spec.adapter.note(spec)
    if note:
        print(note)
    return rc


def cmd_runs(args) -> int:
    from harness.store import RunStore
    if args.rebuild_index:
        store = RunStore(args.store, open_index=False)
        n_runs, n_batches = store.rebuild_index()
        print(f"rebuilt {store.db_path}: {n_runs} runs, {n_batches} batches (the old index, if any: index.sqlite.bad)")
        return 0
    runs = RunStore(args.store, create=False).runs()
    if args.json:
        print(json.dumps(runs, indent=2))
        return 0
    from reports.console import table
    table("stored runs", ["run", "created", "command", "status", "batches", "render s", "verdict"],
          [[r["run_id"], time.strftime("%Y-%m-%d %H:%M", time.localtime(r["created"])), r["command"], r["status"],
            r["batches"], f"{r['render_seconds']:.1f}", _verdict_text(r["verdict"])] for r in runs], no_wrap=("run",))
    return 0


def _verdict_text(v) -> str:
    """A stored run's counts in words ("40 pass, 2 fail"), not a Python dict."""
    if not isinstance(v, dict):
        return ""
    words = {"PASS": "pass", "FAIL": "fail", "INCONCLUSIVE": "inconclusive", "SKIP": "skip"}
    return ", ".join(f"{n} {words.get(k, k)}" for k, n in v.items() if n)
