"""The ``furnace`` command line.

Every error a user can cause becomes one line on stderr and a non-zero exit
(2 for bad usage or input); tracebacks are reserved for bugs.
"""
from __future__ import annotations

import argparse
import textwrap
import json
import sys

from estimators.memory import keep_freed_memory
from harness.errors import EXIT_CODES, FurnaceError, interrupt_behind, interrupt_code

from . import args as T
from .bench import add_commands as add_bench_commands
from .compare import add_commands as add_compare_commands
from .cycles import add_commands as add_cycles_commands
from .diagnose import add_commands as add_diagnose_commands
from .stress import add_commands as add_stress_commands
from .run import add_commands

EXIT_OK, EXIT_USAGE = EXIT_CODES["pass"], EXIT_CODES["usage"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise FurnaceError(f"{message} (see {self.prog} --help)", EXIT_USAGE)


def _scene_rows():
    import analytic_scenes as A
    from estimators.variants import VARIANTS, applicable
    base = ["uniform", "brdf", "light", "mis-balance", "mis-power"]
    rows = []
    for name in A.names():
        e = A.get(name)
        s = e.scene()
        apps = [v for v in base if applicable(s, VARIANTS[v][0])[0]]
        rows.append({"name": name, "summary": e.summary, "tags": list(e.tags),
                     "estimators": apps, "closed_form_variance": sorted(e.variances)})
    return rows


def cmd_scenes(args) -> int:
    rows = _scene_rows()
    if args.json:
        print(json.dumps(rows, indent=2))
        return EXIT_OK
    from reports.console import table
    table("analytic scenes", ["scene", "what it tests", "estimators that apply"],
          [[r["name"], r["summary"], ", ".join(r["estimators"])] for r in rows])
    return EXIT_OK


def cmd_estimators(args) -> int:
    from estimators.variants import VARIANTS
    if args.json:
        print(json.dumps([{"name": k, "description": d} for k, (_, d) in VARIANTS.items()], indent=2))
        return EXIT_OK
    from reports.console import table
    table("estimator variants", ["name", "description"], [[k, d] for k, (_, d) in VARIANTS.items()])
    return EXIT_OK


def _get_scene(name: str):
    import analytic_scenes as A
    try:
        return A.get(name)
    except A.UnknownSceneError as e:
        raise FurnaceError(str(e)) from None


def cmd_export(args) -> int:
    from analytic_scenes import export as X
    entry = _get_scene(args.scene)
    scene = entry.scene(args.width, args.height)
    try:
        if args.format == "json":
            text = X.to_json(scene)
        else:
            text = X.to_mitsuba_xml(scene, spp=args.spp)
    except X.UnsupportedExport as e:
        raise FurnaceError(f"cannot export {args.scene!r} as {args.format}: {e}") from None
    if args.output in (None, "-"):
        sys.stdout.write(text)
    else:
        try:
            with open(args.output, "w") as f:
                f.write(text)
        except OSError as e:
            raise FurnaceError(f"cannot write {args.output}: {e.strerror}") from None
        print(f"wrote {args.output}", file=sys.stderr)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="furnace", description="Convergence and variance tests for Monte Carlo path tracers.",
                epilog=EXIT_STATUS + "\n\nNO_COLOR set: no colours or styles in any output.",
                formatter_class=argparse.RawDescriptionHelpFormatter)
    from importlib.metadata import PackageNotFoundError, version
    try:
        v = version("furnace")
    except PackageNotFoundError:         # (run from a checkout that was never installed)
        v = "unknown (not installed)"
    p.add_argument("--version", action="version", version=f"furnace {v}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    sp = sub.add_parser("scenes", help="list the analytic scenes")
    sp.add_argument("--json", action="store_true", help="machine-readable list")
    sp.set_defaults(func=cmd_scenes)
    sp = sub.add_parser("estimators", help="list the reference tracer's estimator variants")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=cmd_estimators)
    sp = sub.add_parser("export", help="export a scene (Mitsuba XML or furnace JSON)")
    sp.add_argument("scene")
    sp.add_argument("--format", choices=["mitsuba-xml", "json"], default="mitsuba-xml")
    sp.add_argument("-o", "--output", default=None, help="output path ('-' or omitted: stdout)")
    sp.add_argument("--width", type=T.positive_int, default=None)
    sp.add_argument("--height", type=T.positive_int, default=None)
    sp.add_argument("--spp", type=T.positive_int, default=16)
    sp.set_defaults(func=cmd_export)
    add_commands(sub)
    add_bench_commands(sub)
    add_stress_commands(sub)
    add_diagnose_commands(sub)
    add_cycles_commands(sub)
    add_compare_commands(sub)
    for name, sp in sub.choices.items():
        sp.formatter_class = argparse.RawDescriptionHelpFormatter
        sp.epilog = "\n".join(("examples:",) + tuple("  " + x for x in EXAMPLES[name])) + "\n\n" + (
            COMPARE_EXIT_STATUS if name in ("compare", "baseline") else EXIT_STATUS)
    return p


COMPARE_EXIT_STATUS = textwrap.fill(
    "exit status: 0 nothing got worse and every case could be judged; 1 a case got worse (or newly fails its own "
    "checks); 2 bad usage or input; 3 nothing got worse but some case was inconclusive (it says what it would "
    "need); 130 interrupted (Ctrl-C); 143 terminated (SIGTERM)", 79)

EXIT_STATUS = textwrap.fill(
    "exit status: 0 every check passed and could see the target bias; 1 a check failed; 2 bad usage or input; "
    "3 nothing failed but some check was inconclusive (it could not have seen the target bias: it says the "
    "samples it would need), or every check was skipped (nothing was verified); 130 interrupted (Ctrl-C); "
    "143 terminated (SIGTERM)", 79)

EXAMPLES = {
    "scenes": ["furnace scenes", "furnace scenes --json | jq '.[].name'"],
    "estimators": ["furnace estimators"],
    "export": ["furnace export sphere-light-plane -o slp.xml --width 64 --height 64 --spp 256",
               "furnace export sphere-light-plane --format json -o my-scene.json   # edit, then --scene-file"],
    "suite": ["furnace suite", "furnace suite --scenes closed-furnace-0.9 --estimators brdf-rr-albedo --report r/",
              "furnace suite --executor dask --scheduler tcp://head:8786 --profile full"],
    "runs": ["furnace runs", "furnace runs --json"],
    "validate": ["furnace validate --renderer mitsuba --report r/",
                 "furnace validate --renderer 'cmd:myrender {scene} --spp {spp} --seed {seed} -o {output}' "
                 "--independent-pixels",
                 "furnace validate --renderer python:mypkg.render:render --scenes closed-furnace-0.9",
                 "furnace validate --renderer mitsuba --scene-file my-scene.json --against reference"],
    "bench": ["furnace bench", "furnace bench --scenes sphere-light-plane --budget 5 --report r/"],
    "report": ["furnace report -o r/", "furnace report RUN_ID RUN_ID -o r/"],
    "diagnose": ["furnace diagnose --renderer reference:broken:light-pdf-x2 --scene disk-light-plane",
                 "furnace diagnose --renderer mitsuba --scene closed-furnace-0.5 --axes depth technique --report r/"],
    "setup-cycles": ["furnace setup-cycles && furnace validate --renderer cycles",
                     "furnace setup-cycles --prefix /opt/cycles   # then FURNACE_CYCLES_PYTHON=/opt/cycles/bin/python"],
    "compare": ["furnace compare BASE_RUN NEW_RUN --markdown summary.md",
                "furnace compare furnace-baseline.json latest --compare-time",
                "furnace compare --render mitsuba:path mitsuba:direct --scenes closed-furnace-0.5 sphere-light-plane"],
    "baseline": ["furnace baseline save latest -o furnace-baseline.json",
                 "furnace validate --renderer 'cmd:...' --baseline furnace-baseline.json --markdown summary.md"],
    "stress": ["furnace stress --list", "furnace stress --families sphere-light-shrink --renderer mitsuba --report r/"],
}


def main(argv=None) -> int:
    """The command line; ``argv`` None: the program's own (``sys.argv``). Called with a list (from
    Python, a test), the signal handlers it changes are put back when it returns."""
    import signal
    import threading
    from harness.lifecycle import sigterm_as_interrupt
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if argv is not None and main_thread else None
    try:
        with sigterm_as_interrupt():
            return _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _main(argv) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return EXIT_USAGE
        keep_freed_memory()             # the command's processes reuse freed arrays (its docstring)
        return int(args.func(args))
    except FurnaceError as e:
        if e.code in (EXIT_CODES["interrupted"], EXIT_CODES["terminated"]):
            _calm()
        print(f"furnace: error: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt as e:
        _calm()
        return _interrupted(e)
    except BrokenPipeError:              # `furnace suite | head`: the reader left; results are written
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as e:
        cause = interrupt_behind(e)     # cleanup code that broke while an interrupt unwound it
        if cause is None:
            raise
        return _interrupted(cause)


def _calm() -> None:
    """After an interrupt is handled, a second Ctrl-C (or SIGTERM) must not interrupt the shutdown
    that joins the pool's threads (it printed a threading traceback): the first one ends the run."""
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)


def _interrupted(e: KeyboardInterrupt) -> int:
    from harness.lifecycle import interrupt_message
    print(f"furnace: {interrupt_message(e)}", file=sys.stderr)
    return interrupt_code(e)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
