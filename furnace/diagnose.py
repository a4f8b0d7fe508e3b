"""``furnace diagnose``: a failing case again under controlled variations (see harness.diagnose)."""
from __future__ import annotations

from harness.errors import EXIT_CODES, FurnaceError

from harness.diagnose import command_for

from .run import _common_run_args, execute, options_from_args, renderer_spec


def add_commands(sub):
    sp = sub.add_parser("diagnose", help="where a bias comes from: depth, technique, roulette, light selection, "
                                         "precision, sampler, sample count, region",
                        description="Runs one case again under controlled variations, each with its own test "
                                    "(Holm over the whole diagnosis), and names the component the pattern points "
                                    "to.")
    sp.add_argument("--renderer", required=True, help="the renderer spec (reference:VARIANT, mitsuba, ...)")
    sp.add_argument("--scene", required=True, help="a catalogue scene")
    sp.add_argument("--axes", nargs="+", metavar="AXIS", default=None,
                    help="axes to run (default: all that apply): depth technique roulette light-selection "
                         "precision sampler engine sample-count region")
    _common_run_args(sp, scenes=False)
    sp.set_defaults(func=cmd_diagnose)


def cmd_diagnose(args) -> int:
    import analytic_scenes as A
    from harness.diagnose import AXES, analyse, plan_diagnosis
    from harness.suite import PROFILES, Cases, Settings
    from reports.diagnose import print_diagnosis
    spec = renderer_spec(args)
    try:
        A.get(args.scene)
    except A.UnknownSceneError as e:
        raise FurnaceError(str(e)) from None
    axes = tuple(args.axes) if args.axes else AXES
    bad = [a for a in axes if a not in AXES]
    if bad:
        raise FurnaceError(f"unknown axis {bad[0]!r}; choose from {', '.join(AXES)}")
    size = PROFILES[args.profile].size
    base, steps, skipped = plan_diagnosis(spec, args.scene, size, axes)
    plan = Cases([base] + [s.case for s in steps], [], [])
    settings = Settings(command="diagnose", renderer=spec, scenes=(args.scene,), estimators=None,
                        against="closed-form", alpha=args.alpha, target_bias=args.target_bias,
                        tolerance=args.tolerance, profile=args.profile, seed=args.seed)
    scene = A.get(args.scene).scene(size, size)

    def extra(verdict):
        d = analyse(base, steps, verdict, scene, args.alpha, args.tolerance or args.target_bias)
        d["skipped_axes"] = skipped
        d["reproduce"] = {a: command_for(spec, args.scene, [a], args.seed, target_bias=args.target_bias,
                                         alpha=args.alpha, tolerance=args.tolerance) for a in axes if a not in skipped}
        return "diagnosis", d, print_diagnosis
    rc = execute(options_from_args(args), settings, f"furnace diagnose {spec.text} on {args.scene}", plan=plan,
                 extra=extra)
    # (a diagnosis of a failing case is the point: the case's own FAIL is not the command's)
    return EXIT_CODES["pass"] if rc in (EXIT_CODES["pass"], EXIT_CODES["fail"], EXIT_CODES["inconclusive"]) else rc


__all__ = ["add_commands", "command_for"]
