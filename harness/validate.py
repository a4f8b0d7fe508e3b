"""``furnace validate``: another renderer through the same checks.

Against the closed forms by default; with ``--against reference``, also a
two-sample Welch test against the reference tracer on every scene.
"""
from __future__ import annotations

from .errors import FurnaceError

# scenes whose answer is one bounce of direct light: a direct-lighting
# integrator must match them, and cannot match the others
SINGLE_BOUNCE = {"open-furnace-diffuse", "mirror-furnace", "mixture-furnace", "phong-furnace", "ggx-furnace",
                 "sphere-light-plane", "rect-lights-plane", "disk-light-plane"}


def _has_delta(scene) -> bool:
    from analytic_scenes.model import DELTA_KINDS

    def delta(m):
        if m.kind == "mixture":
            return any(delta(c) for c in m.components)
        return m.kind in DELTA_KINDS
    return any(delta(o.material) for o in scene.objects)


def add_validate(sub, positive_int, common):
    sp = sub.add_parser("validate", help="validate another renderer against the closed forms")
    sp.add_argument("--renderer", required=True,
                    help="mitsuba | mitsuba:direct | 'cmd:TEMPLATE' | python:module:function | reference:VARIANT")
    sp.add_argument("--integrator", choices=["path", "direct", "ptracer"], default=None,
                    help="Mitsuba integrator (shorthand for --renderer mitsuba:INTEGRATOR)")
    sp.add_argument("--emitter-samples", type=positive_int, default=None, help="Mitsuba direct: emitter samples")
    sp.add_argument("--bsdf-samples", type=int, default=None, help="Mitsuba direct: BSDF samples (0 allowed)")
    sp.add_argument("--mitsuba-variant", choices=["auto", "llvm_ad_rgb", "scalar_rgb"], default=None)
    sp.add_argument("--scene-format", choices=["mitsuba-xml", "json"], default="mitsuba-xml",
                    help="scene file handed to a cmd: renderer")
    sp.add_argument("--timeout", type=float, default=600.0, help="seconds per cmd: render before it counts as hung")
    sp.add_argument("--against", choices=["closed-form", "reference"], default="closed-form")
    sp.add_argument("--independent-pixels", action="store_true",
                    help="the renderer guarantees independent pixels: combine per-pixel tests")
    common(sp, positive_int)
    sp.set_defaults(func=cmd_validate)


def _spec(args) -> str:
    spec = args.renderer
    if spec == "mitsuba" or spec.startswith("mitsuba:") or spec.startswith("mitsuba?"):
        base, _, q = spec.partition("?")
        integ = args.integrator or (base.split(":", 1)[1] if ":" in base else "path")
        opts = [x for x in q.split("&") if x]
        if args.emitter_samples is not None:
            opts.append(f"emitter_samples={args.emitter_samples}")
        if args.bsdf_samples is not None:
            if args.bsdf_samples < 0:
                raise FurnaceError(f"--bsdf-samples must be >= 0, got {args.bsdf_samples}")
            opts.append(f"bsdf_samples={args.bsdf_samples}")
        if args.mitsuba_variant:
            opts.append(f"variant={args.mitsuba_variant}")
        return f"mitsuba:{integ}" + ("?" + "&".join(opts) if opts else "")
    if args.integrator or args.emitter_samples is not None or args.bsdf_samples is not None:
        raise FurnaceError("--integrator, --emitter-samples and --bsdf-samples apply to Mitsuba only")
    return spec


def cmd_validate(args) -> int:
    import os
    import analytic_scenes as A
    from analytic_scenes import export as X
    from .renderers import make_renderer
    from .suite import PROFILES, Case
    from .suite_cli import _check_names, execute
    _check_names(args)
    if args.timeout <= 0:
        raise FurnaceError(f"--timeout must be > 0, got {args.timeout:g}")
    os.environ["FURNACE_SCENE_FORMAT"] = args.scene_format
    os.environ["FURNACE_CMD_TIMEOUT"] = str(args.timeout)
    spec = _spec(args)
    r = make_renderer(spec)                         # bad specs fail here, in one line
    is_mitsuba = spec.startswith("mitsuba")
    direct = is_mitsuba and spec.startswith("mitsuba:direct")
    independent = args.independent_pixels or is_mitsuba or spec.startswith("reference:")
    size = PROFILES[args.profile].size
    cases, comparisons = [], []
    for name in args.scenes or A.names():
        scene = A.get(name).scene(size, size)
        skip = ""
        if is_mitsuba or (spec.startswith("cmd:") and args.scene_format == "mitsuba-xml"):
            try:
                X.to_mitsuba_xml(scene)
            except X.UnsupportedExport as e:
                skip = f"not expressible for this renderer: {e}"
        if direct and name not in SINGLE_BOUNCE:
            skip = "direct lighting only: this scene's answer needs more than one bounce"
        elif direct and "bsdf_samples=0" in spec and _has_delta(scene):
            skip = "emitter samples only: light sampling cannot reach light through a delta (mirror) lobe"
        elif spec.startswith("mitsuba:ptracer") and _has_delta(scene):
            skip = "a light tracer cannot connect to a pinhole camera through a delta lobe the camera sees"
        c = Case(name, spec, ("unbiased", "pixels"), size, skip=skip, independent_pixels=independent)
        cases.append(c)
        if args.against == "reference":
            comparisons.append((c, Case(name, "reference:mis-power", (), size)))
    config = {"renderer": spec, "scenes": args.scenes, "alpha": args.alpha, "target_bias": args.target_bias,
              "tolerance": args.tolerance, "profile": args.profile, "seed": args.seed, "against": args.against}
    title = f"furnace validate {spec}"
    rc = execute(args, cases, [], "validate", config, title, comparisons=comparisons)
    variant = getattr(r, "variant", None)
    if is_mitsuba:
        from .renderers.mitsuba import _mitsuba
        _, variant, note = _mitsuba(r.variant_request)
        print(f"Mitsuba variant that ran: {variant} ({note or 'as requested'})")
    return rc
