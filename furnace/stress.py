"""``furnace stress``: the stress families through the suite's checks."""
from __future__ import annotations

from . import args as T
from .run import _common_run_args, execute, options_from_args, renderer_spec


def add_commands(sub):
    sp = sub.add_parser("stress", help="numerical edges: tiny, grazing and touching lights, albedo near 1, scenes "
                                       "far away or scaled; bias, variance growth, first failure",
                        description="Each stress family sweeps one parameter to a numerical edge; every member has "
                                    "a closed form. --list says what each sweeps and why it breaks renderers.")
    sp.add_argument("--list", action="store_true", help="list the families and exit")
    sp.add_argument("--families", nargs="+", metavar="FAMILY", help="families to run (default: all)")
    sp.add_argument("--renderer", default=None, help="a renderer spec (default: our estimators for each family)")
    sp.add_argument("--float32", action="store_true", help="also run our estimators in float32")
    _common_run_args(sp, scenes=False)
    sp.set_defaults(func=cmd_stress, profile="stress")


def _list() -> int:
    from analytic_scenes.stress import FAMILIES
    from reports.console import table
    table("stress families", ["family", "sweeps", "values", "why it breaks renderers", "theory"],
          [[f.name, f.parameter, ", ".join(f"{v:g}" for v in f.values), f.why, f.expect] for f in FAMILIES.values()])
    return 0


def cmd_stress(args) -> int:
    if args.list:
        return _list()
    from harness.stress import families, stress_cases, summarise
    from harness.suite import Settings
    from reports.stress import print_stress
    fams = families(args.families)
    spec = renderer_spec(args)
    plan = stress_cases(fams, spec, ("float64", "float32") if args.float32 else ("float64",))
    settings = Settings(command="stress", renderer=spec, scenes=None, estimators=None, against="closed-form",
                        alpha=args.alpha, target_bias=args.target_bias, tolerance=args.tolerance,
                        profile=args.profile, seed=args.seed)

    def extra(verdict):
        s = summarise(verdict, plan, fams)
        return "stress", s, print_stress
    return execute(options_from_args(args), settings, "furnace stress", plan=plan, extra=extra)


__all__ = ["add_commands", "T"]
