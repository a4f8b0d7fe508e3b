"""``furnace diagnose``: run a failing case again under controlled variations and say where
its bias comes from.

Each variation is a :class:`~harness.suite.Case` (the renderer with one thing changed),
run through the suite, so it is planned, rendered and stored like any case. Axes:

depth
    the renderer at ``max_depth`` 1, 2, 3, 4 against the closed form truncated at that many
    vertices (:func:`~harness.suite.applicability.truncated_reference`): where the bias first
    appears and how it grows;
technique
    BSDF sampling alone, light sampling alone, their MIS combination (ours: the ``emission``
    option; Mitsuba: ``direct`` with emitter / BSDF samples, against the two-vertex closed form);
roulette
    the renderer with and without Russian roulette at a fixed depth;
light-selection
    one light picked uniformly, by power, or every light (ours; where the scene has several);
    Cycles: its light tree on and off (every emitting triangle is a light to it);
precision
    float32 against float64 (ours);
sampler
    the renderer's sample pattern (Cycles: Tabulated Sobol, its default, against blue noise); ours
    draws independent uniforms only;
sample-count
    the renderer at 4, 32 and 256 spp per batch: a bias constant in N, or shrinking like 1/N
    (consistent but biased);
region
    clusters of the base case's per-pixel z-map (halves, quadrants, the border, next to region
    boundaries, grazing pixels), where the renderer's pixels are independent.

Every test of the diagnosis (each variation's image-mean test, each region's and each trend
coefficient's) is decided together with Holm at the run's alpha; a variation that does not
reject and could not have seen the target bias is inconclusive, not "unbiased". The
conclusion names the component from the pattern (:func:`conclude`).
"""
from __future__ import annotations

import math
import shlex
from dataclasses import dataclass

import numpy as np

import analytic_scenes as A
from estimators.theory import has_delta, single_bounce

from .errors import FurnaceError
from .spec import RendererSpec
from .stats import multiple
from .stats.distributions import norm_sf
from .suite import Case
from .suite.applicability import renderer_skip

__all__ = ["AXES", "Step", "plan_diagnosis", "analyse", "conclude", "command_for", "DEPTHS", "SPPS"]

AXES = ("depth", "technique", "roulette", "light-selection", "precision", "sampler", "sample-count", "region")
DEPTHS = (1, 2, 3, 4)
SPPS = (4, 32, 256)
ROULETTE_DEPTH = 6


@dataclass(frozen=True)
class Step:
    axis: str
    label: str
    case: Case
    value: object = None


def _lights(scene) -> int:
    return sum(o.emitter is not None for o in scene.objects) + len(scene.point_lights)


def plan_diagnosis(spec: RendererSpec, scene_name: str, size: int, axes=AXES) -> tuple[Case, list, dict]:
    """(the base case, the steps, {axis: why it was not run})."""
    e = A.get(scene_name)
    if not getattr(e, "closed_form", True):
        raise FurnaceError(f"{scene_name} has no closed form: diagnose needs a catalogue scene")
    scene = e.scene(size, size)
    why = renderer_skip(scene_name, scene, spec)
    if why:
        raise FurnaceError(f"{spec.text} cannot be judged on {scene_name}: {why}")
    base = Case(scene_name, spec, ("unbiased", "pixels"), size, label=f"{scene_name} / {spec.display or spec.label}")
    steps, skipped = [], {}

    def case(sp, label, depth=None, spp=None):
        sp = sp if isinstance(sp, RendererSpec) else RendererSpec.parse(sp, display=None)
        return Case(scene_name, sp, ("unbiased",), size, label=f"{scene_name} / {label}", depth=depth, spp=spp)

    truncatable = e.truncated is not None or single_bounce(scene)
    kind = spec.kind
    cfg = spec.config()
    external = kind in ("cmd", "python")
    if external:
        from .renderers import make_renderer
        takes = make_renderer(spec).accepts
    else:
        def takes(field):
            return False

    def told(**fields):
        return spec.with_variation(**fields)
    for axis in axes:
        if axis == "depth":
            if not truncatable:
                skipped[axis] = "no closed form for truncated paths is known for this scene"
            elif kind == "reference":
                steps += [Step(axis, f"max_depth {d}", case(spec.with_options(max_depth=d), f"max_depth {d}", depth=d), d)
                          for d in DEPTHS]
            elif kind == "mitsuba" and spec.name == "path":
                steps += [Step(axis, f"max_depth {d}", case(spec.with_options(max_depth=d), f"max_depth {d}", depth=d), d)
                          for d in DEPTHS]
            elif kind == "cycles":
                # Cycles counts bounces after the first hit, with light sampled there: max_bounces b is a
                # path of b + 2 vertices (b = 0: direct lighting); one vertex has no Cycles setting
                steps += [Step(axis, f"max_depth {d} (max_bounces {d - 2})",
                               case(spec.with_options(max_bounces=d - 2), f"max_depth {d}", depth=d), d)
                          for d in DEPTHS if d >= 2]
            elif takes("max_depth"):
                steps += [Step(axis, f"max_depth {d}", case(told(max_depth=d), f"max_depth {d}", depth=d), d)
                          for d in DEPTHS]
            else:
                skipped[axis] = f"{spec.display}: furnace cannot set its path depth (a {{max_depth}} field)"
        elif axis == "technique":
            # at two vertices where a closed form for them exists: one scattering, so light sampling
            # alone does not lean on the BSDF sampling that continues a path (or the other way round)
            two = {"max_depth": 2} if truncatable else {}
            at = " at max_depth 2" if truncatable else ""
            if kind == "reference":
                techniques = (("bsdf", "implicit"), ("light", "explicit"), ("mis", "mis"))
                for name, emission in techniques:
                    sp = spec.with_options(emission=emission, **two,
                                           **({"direction": "brdf"} if cfg.direction == "light" else {}))
                    steps.append(Step(axis, _TECHNIQUE[name] + at, case(sp, _TECHNIQUE[name], depth=two.get("max_depth")),
                                      name))
            elif kind == "mitsuba":
                if not truncatable:
                    skipped[axis] = "Mitsuba's techniques are set in its direct integrator, and this scene has no " \
                                    "two-vertex closed form"
                else:
                    opts = {"bsdf": dict(emitter_samples=0, bsdf_samples=1),
                            "light": dict(emitter_samples=1, bsdf_samples=0), "mis": dict(emitter_samples=1, bsdf_samples=1)}
                    for name, o in opts.items():
                        if name == "light" and has_delta(scene):
                            continue        # light sampling cannot reach light through a delta lobe
                        sp = RendererSpec.parse("mitsuba:direct").with_options(
                            variant=spec.option("variant"), **o)
                        steps.append(Step(axis, _TECHNIQUE[name] + " (direct, 2 vertices)",
                                          case(sp, _TECHNIQUE[name] + " (direct)", depth=2), name))
            elif takes("technique"):
                two = {"max_depth": 2} if truncatable and takes("max_depth") else {}
                at = " at max_depth 2" if two else ""
                for name in ("bsdf", "light", "mis"):
                    steps.append(Step(axis, _TECHNIQUE[name] + at, case(told(technique=name, **two), _TECHNIQUE[name],
                                                                         depth=two.get("max_depth")), name))
            else:
                skipped[axis] = f"{spec.display}: furnace cannot choose its sampling technique (a {{technique}} field)"
        elif axis == "roulette":
            if not truncatable:
                skipped[axis] = "no closed form for truncated paths is known for this scene"
            elif kind == "reference" and cfg.rr != "none":
                d = ROULETTE_DEPTH
                steps += [Step(axis, f"Russian roulette ({cfg.rr}) at max_depth {d}",
                               case(spec.with_options(max_depth=d), f"RR on, max_depth {d}", depth=d), "on"),
                          Step(axis, f"no Russian roulette at max_depth {d}",
                               case(spec.with_options(rr="none", max_depth=d), f"RR off, max_depth {d}", depth=d), "off")]
            elif kind == "mitsuba" and spec.name == "path":
                d = ROULETTE_DEPTH
                steps += [Step(axis, f"Russian roulette from vertex 1 at max_depth {d}",
                               case(spec.with_options(max_depth=d, rr_depth=1), f"RR on, max_depth {d}", depth=d), "on"),
                          Step(axis, f"no Russian roulette at max_depth {d}",
                               case(spec.with_options(max_depth=d, rr_depth=1000), f"RR off, max_depth {d}", depth=d),
                               "off")]
            elif takes("roulette") and takes("max_depth"):
                d = ROULETTE_DEPTH
                steps += [Step(axis, f"Russian roulette at max_depth {d}",
                               case(told(max_depth=d, roulette="on"), f"RR on, max_depth {d}", depth=d), "on"),
                          Step(axis, f"no Russian roulette at max_depth {d}",
                               case(told(max_depth=d, roulette="off"), f"RR off, max_depth {d}", depth=d), "off")]
            else:
                skipped[axis] = "the renderer uses no Russian roulette furnace can switch (fields {roulette} and " \
                                "{max_depth})"
        elif axis == "light-selection":
            if kind == "cycles":
                # every emitting triangle is a light to Cycles: its light tree (on by default) picks one by
                # the shading point's view of the tree's nodes, without it by power
                for on in (True, False):
                    name = "tree" if on else "power"
                    steps.append(Step(axis, f"lights: {_PICK[name]}",
                                      case(spec.with_options(light_tree=str(on).lower()), f"light_tree {str(on).lower()}"),
                                      name))
            elif _lights(scene) < 2:
                skipped[axis] = "the scene has one light"
            elif takes("light_pick"):
                for pick in ("uniform", "power", "all"):
                    steps.append(Step(axis, f"lights: {_PICK[pick]}", case(told(light_pick=pick), f"lights {pick}"),
                                      pick))
            elif kind != "reference":
                skipped[axis] = f"{spec.display}: furnace cannot choose how it picks a light (a {{light_pick}} field)"
            else:
                emission = cfg.emission if cfg.emission != "implicit" else "mis"
                for pick in ("uniform", "power", "all"):
                    sp = spec.with_options(light_pick=pick, emission=emission)
                    steps.append(Step(axis, f"lights: {_PICK[pick]}", case(sp, f"lights {pick}"), pick))
        elif axis == "precision":
            if kind != "reference":
                skipped[axis] = f"{spec.display}: one precision"
            else:
                for dt in ("float64", "float32"):
                    steps.append(Step(axis, dt, case(spec.with_options(dtype=dt), dt), dt))
        elif axis == "sampler":
            if kind != "cycles":
                skipped[axis] = f"{spec.display}: furnace cannot choose its sample pattern" if kind != "reference" \
                    else "our tracer draws independent uniforms only"
            else:
                for pat in ("TABULATED_SOBOL", "BLUE_NOISE"):
                    steps.append(Step(axis, f"sample pattern {pat.lower()}",
                                      case(spec.with_options(sampling_pattern=pat), f"pattern {pat.lower()}"), pat))
        elif axis == "sample-count":
            steps += [Step(axis, f"{n} spp per batch", case(spec, f"{n} spp", spp=n), n) for n in SPPS]
        elif axis == "region":
            pass                      # read off the base case's batches (see _region_tests)
        else:
            raise FurnaceError(f"unknown diagnosis axis {axis!r}; choose from {', '.join(AXES)}")
    return base, steps, skipped


def command_for(spec, scene: str, axes=None, seed: int = 0) -> str:
    """The command line that runs (part of) a diagnosis."""
    parts = ["furnace", "diagnose", "--renderer", spec.text, "--scene", scene]
    if spec.pixel_filter != "box":
        parts += ["--pixel-filter", spec.pixel_filter]
    if axes:
        parts += ["--axes", *axes]
    if seed:
        parts += ["--seed", str(seed)]
    return shlex.join(parts)


_TECHNIQUE = {"bsdf": "BSDF sampling alone", "light": "light sampling alone", "mis": "MIS of both"}
_PICK = {"uniform": "one picked uniformly", "power": "one picked by power", "all": "every light",
         "tree": "one picked by Cycles' light tree"}


# ---------------------------------------------------------------------------------- analysis
def _mean_row(rows, case):
    return next((r for r in rows if r.case == case.name and r.check.name == "image-mean"), None)


def _regions(scene, mask) -> list:
    """(name, pixel mask, complement's name) of the regions the z-map is read in."""
    H, W = mask.shape
    ii, jj = np.mgrid[0:H, 0:W]
    out = [("left half", jj < W // 2), ("right half", jj >= W // 2), ("top half", ii < H // 2),
           ("bottom half", ii >= H // 2)]
    for name, sel in (("top-left quadrant", (ii < H // 2) & (jj < W // 2)),
                      ("top-right quadrant", (ii < H // 2) & (jj >= W // 2)),
                      ("bottom-left quadrant", (ii >= H // 2) & (jj < W // 2)),
                      ("bottom-right quadrant", (ii >= H // 2) & (jj >= W // 2))):
        out += [(name, sel), (f"outside the {name}", ~sel)]
    out.append(("image border", (ii == 0) | (jj == 0) | (ii == H - 1) | (jj == W - 1)))
    out.append(("image interior", ~out[-1][1]))
    if not mask.all():
        grown = ~mask
        for _ in range(2):
            g = grown.copy()
            g[1:] |= grown[:-1]
            g[:-1] |= grown[1:]
            g[:, 1:] |= grown[:, :-1]
            g[:, :-1] |= grown[:, 1:]
            grown = g
        out += [("next to region boundaries", grown), ("away from region boundaries", ~grown)]
    graz = _grazing(scene)
    if graz is not None:
        out += [("grazing pixels (cos < 0.3)", graz), ("frontal pixels", ~graz)]
    return out


def _grazing(scene):
    from analytic_scenes.reference import first_hit
    cam = scene.camera
    H, W = cam.height, cam.width
    rows, cols = np.divmod(np.arange(H * W), W)
    d = cam.directions(rows, cols, np.full(H * W, 0.5), np.full(H * W, 0.5))
    o = np.broadcast_to(np.asarray(cam.origin, float), d.shape)
    t, idx = first_hit(scene, o, d)
    cos = np.ones(H * W)
    for k, obj in enumerate(scene.objects):
        sel = idx == k
        if not sel.any():
            continue
        s = obj.shape
        p = o[sel] + t[sel, None] * d[sel]
        if s.kind == "sphere":
            n = (p - np.asarray(s.center)) / s.radius
        else:
            n = np.broadcast_to(np.asarray(s.normal, float) / np.linalg.norm(s.normal), p.shape)
        cos[sel] = np.abs(np.einsum("ij,ij->i", n, d[sel]))
    g = (cos < 0.3).reshape(H, W)
    return g if g.any() and not g.all() else None


def analyse(base: Case, steps: list, verdict, scene, alpha: float, target: float) -> dict:
    """The diagnosis from the run's rows: every test decided together (Holm at ``alpha``)."""
    tests = []          # (kind, key, p)
    step_rows = []
    for st in steps:
        r = _mean_row(verdict.rows, st.case)
        step_rows.append(r)
        if r is not None and r.status != "SKIP" and math.isfinite(r.check.p_value):
            tests.append(("step", len(step_rows) - 1, float(r.check.p_value)))
    # sample-count trend: b(N) = c0 + c1 / N by weighted least squares over the fixed-spp steps
    trend = _trend([(st, r) for st, r in zip(steps, step_rows) if st.axis == "sample-count"])
    if trend is not None:
        tests += [("trend", "constant", trend["p_constant"]), ("trend", "1/N", trend["p_inverse"])]
    regions = _region_tests(verdict, base, scene)
    for i, reg in enumerate(regions):
        tests.append(("region", i, reg["p"]))
    reject, adj = multiple.holm([t[2] for t in tests], alpha) if tests else ([], [])
    decided = {(t[0], t[1]): (bool(rj), float(a)) for t, rj, a in zip(tests, reject, adj)}
    out_steps = []
    for i, (st, r) in enumerate(zip(steps, step_rows)):
        d = {"axis": st.axis, "label": st.label, "value": st.value, "renderer": st.case.spec.text,
             "depth": st.case.depth, "spp": st.case.spp}
        if r is None:
            d.update(status="failed", reason="no image-mean row (the renderer failed)")
        elif r.status == "SKIP":
            d.update(status="skipped", reason=r.check.message)
        else:
            rj, a = decided.get(("step", i), (False, 1.0))
            c = r.check
            det = r.detectable
            exact = c.se == 0 and c.bias == 0           # every batch exactly the closed form
            status = "biased" if rj else ("unbiased" if exact or (det is not None and det <= target)
                                          else "inconclusive")
            d.update(status=status, bias=c.bias, se=c.se, ci=list(c.ci) if c.ci else None, p=c.p_value, adjusted_p=a,
                     detectable=det, spp_used=r.spp, batches=r.batches)
        out_steps.append(d)
    if trend is not None:
        trend["constant_significant"] = decided[("trend", "constant")][0]
        trend["inverse_significant"] = decided[("trend", "1/N")][0]
    for i, reg in enumerate(regions):
        reg["significant"], reg["adjusted_p"] = decided[("region", i)]
    base_row = _mean_row(verdict.rows, base)
    base_failed = any(r.case == base.name and r.status == "FAIL" for r in verdict.rows)
    seeds = next((r for r in verdict.rows if r.case == base.name and r.check.name == "seeds"), None)
    result = {"scene": base.scene, "renderer": base.spec.text, "steps": out_steps, "trend": trend,
              "regions": regions, "tests": len(tests), "alpha": alpha,
              "seeds": None if seeds is None else {"status": seeds.status, "message": seeds.check.message},
              "base": None if base_row is None else {"status": "FAIL" if base_failed else base_row.status,
                                                     "bias": base_row.check.bias,
                                                     "ci": list(base_row.check.ci) if base_row.check.ci else None,
                                                     "p": base_row.check.p_value}}
    result["conclusion"], result["components"] = conclude(result)
    return result


def _trend(pairs):
    pts = [(st.value, r.check.bias, r.check.se) for st, r in pairs
           if r is not None and r.status != "SKIP" and r.check.se and math.isfinite(r.check.bias or math.nan)]
    if len(pts) < 3:
        return None
    n = np.array([p[0] for p in pts], float)
    b = np.array([p[1] for p in pts], float)
    se = np.array([p[2] for p in pts], float)
    X = np.stack([np.ones_like(n), 1.0 / n], axis=1)
    w = 1.0 / se ** 2
    XtW = X.T * w
    cov = np.linalg.inv(XtW @ X)
    coef = cov @ XtW @ b
    z = coef / np.sqrt(np.diag(cov))
    p = [float(min(1.0, 2 * norm_sf(abs(v)))) for v in z]
    return {"spp": n.tolist(), "bias": b.tolist(), "se": se.tolist(), "constant": float(coef[0]),
            "inverse": float(coef[1]), "p_constant": p[0], "p_inverse": p[1]}


def _region_tests(verdict, base: Case, scene) -> list:
    """The image-mean test restricted to each region (and so its bias with CI in relative units):
    per batch, the region's total against the closed form's, a t test across batches. Valid with
    correlated pixels and skewed samples alike, as the whole image's test is."""
    from .stats import checks
    got = verdict.data.get(base.name)
    if got is None:
        return []
    st, ref = got
    # a pixel every batch renders exactly (the background of a furnace) carries no evidence either way
    with np.errstate(invalid="ignore"):
        exact = np.all(np.abs(st.means - ref.value[None]) <= 1e-12 * (np.abs(ref.value[None]) + 1e-300), axis=(0, 3))
    live = ref.mask & ~exact
    out = []
    for name, sel in _regions(scene, live):
        m = sel & live
        if m.sum() < 4 or not np.any(ref.value[m] > 0):
            continue
        c = checks.global_mean_test(st.means, ref.value, m, 0.01, _dark_ok=False)
        if c.skipped or not math.isfinite(c.p_value):
            continue
        out.append({"region": name, "pixels": int(m.sum()), "bias": c.bias, "se": c.se,
                    "ci": list(c.ci) if c.ci else None, "p": float(c.p_value)})
    return out


# ---------------------------------------------------------------------------------- conclusion
def _by_axis(d, axis):
    return [s for s in d["steps"] if s["axis"] == axis]


def _biased(steps):
    return [s for s in steps if s["status"] == "biased"]


CONTRAST_Z = 3.0
"""A variation counts as free of a bias another one shows only if it passed and the two biases
differ by more than this many standard errors: a variation with less power that merely failed to
reject is no evidence that the component it leaves out is the culprit."""


def _differs(a, b) -> bool:
    if a.get("bias") is None or b.get("bias") is None or a.get("se") is None or b.get("se") is None:
        return False
    return abs(a["bias"] - b["bias"]) > CONTRAST_Z * math.hypot(a["se"], b["se"])


def _statuses(steps) -> dict:
    """{value: 'biased' | 'unbiased' | other} where 'unbiased' is kept only for a step that is
    shown free of the smallest bias among the biased steps (see ``CONTRAST_Z``)."""
    biased = [s for s in steps if s["status"] == "biased"]
    ref = min(biased, key=lambda s: abs(s["bias"])) if biased else None
    out = {}
    for s in steps:
        st = s["status"]
        if st == "unbiased" and ref is not None and not _differs(s, ref):
            st = "inconclusive"
        out[s["value"]] = st
    return out


def conclude(d) -> tuple[str, list]:
    """A paragraph naming the component, from the pattern of the axes; and the components named."""
    parts, comps = [], []
    base = d.get("base") or {}
    if base.get("status") == "PASS" and not any(s["status"] == "biased" for s in d["steps"]) \
            and not any(r.get("significant") for r in d.get("regions") or []):
        return ("Diagnosis: no variation shows a bias, and the case passes as rendered: nothing to localise "
                f"({len(d['steps'])} variations, {d['tests']} tests)."), []
    if (d.get("seeds") or {}).get("status") == "FAIL":
        parts.append("the renderer gives the same image for different seeds (" + d["seeds"]["message"] + "): its "
                     "batches are not independent, so no test of it, and no variation, means anything until it uses "
                     "its seed")
        comps.append("seed")
    tech = _statuses(_by_axis(d, "technique"))
    if tech:
        b = {k for k, v in tech.items() if v == "biased"}
        clean = {k for k, v in tech.items() if v == "unbiased"}
        if b == {"mis"} and {"bsdf", "light"} <= clean:
            parts.append("biased only when light and BSDF samples are combined: each technique alone is right, so "
                         "the MIS weights are wrong (the two techniques' pdfs disagree for some points)")
            comps.append("mis-weights")
        elif "light" in b and "bsdf" in clean:
            parts.append("biased when lights are sampled and not with BSDF sampling alone: light sampling (the "
                         "light's pdf, its sample weight, its visibility), or the weight a BSDF-sampled hit of a light "
                         "gets when lights are sampled too (counted twice or not at all)")
            comps.append("light-sampling")
        elif "bsdf" in b and "light" in clean:
            parts.append("biased with BSDF sampling and not with light sampling alone: BSDF sampling (its pdf or its "
                         "sample weight) or emission found by hitting a light")
            comps.append("bsdf-sampling")
        elif b and b == set(tech) - {k for k, v in tech.items() if v in ("skipped", "failed")}:
            parts.append("biased with every sampling technique: not in how directions or lights are sampled, but in "
                         "what they share (the BSDF's value, emission, Russian roulette, the camera)")
            comps.append("shared")
        elif not b and clean:
            parts.append("every technique alone and combined is right at the tested depth")
    rr = _statuses(_by_axis(d, "roulette"))
    if rr.get("on") == "biased" and rr.get("off") == "unbiased":
        parts.append("biased with Russian roulette and right without it: the roulette (its survival probability or "
                     "the division by it)")
        comps.append("russian-roulette")
    depth = _by_axis(d, "depth")
    if depth:
        first = next((s for s in depth if s["status"] == "biased"), None)
        if first is not None and first["value"] > 1 and not all(
                s["status"] == "unbiased" and _differs(s, first) or (s.get("se") == 0 and s.get("bias") == 0)
                for s in depth if s["value"] < first["value"]):
            parts.append(f"biased from max_depth {first['value']} on; shorter paths are not shown free of it")
            first = None
        elif first is not None:
            grows = [f"{s['value']}: {s['bias']:+.3g}" for s in depth if s.get("bias") is not None]
            where = "at the camera ray (what is seen directly)" if first["value"] == 1 else \
                f"from vertex {first['value']} on (the {_ordinal(first['value'] - 1)} bounce)"
            parts.append(f"the bias first appears {where}; by max_depth {', '.join(grows)}")
            comps.append(f"depth>={first['value']}")
        elif all(s["status"] == "unbiased" for s in depth):
            parts.append(f"every depth up to {depth[-1]['value']} vertices is right: the bias needs longer paths")
    picks = _statuses(_by_axis(d, "light-selection"))
    if picks:
        bp = {k for k, v in picks.items() if v == "biased"}
        if bp and "all" not in bp and picks.get("all") == "unbiased":
            parts.append("biased only when one light is picked at random: the light-selection probability (in the "
                         "sample's weight or in the MIS weights)")
            comps.append("light-selection")
        if picks.get("tree") == "biased" and picks.get("power") == "unbiased":
            parts.append("biased only with Cycles' light tree: the probability with which the tree picks a light "
                         "(in the sample's weight or in the MIS weight of a BSDF-sampled hit of it)")
            comps.append("light-tree")
    pats = _statuses(_by_axis(d, "sampler"))
    bad_pats = sorted(k for k, v in pats.items() if v == "biased")
    if bad_pats and any(v == "unbiased" for v in pats.values()):
        parts.append(f"biased only with the sample pattern {', '.join(p.lower() for p in bad_pats)}: its samples are "
                     "not uniform and independent enough for this integrand (a correlation between the dimensions "
                     "of a path, e.g. from one bounce to a later one)")
        comps.append("sampler")
    prec = _statuses(_by_axis(d, "precision"))
    if prec.get("float32") == "biased" and prec.get("float64") == "unbiased":
        parts.append("biased in float32 only: precision (ray offsets, cancellation, a pdf that rounds)")
        comps.append("float32")
    tr = d.get("trend")
    if tr:
        if tr["inverse_significant"] and not tr["constant_significant"]:
            parts.append("the bias shrinks like 1/N with the samples per batch: consistent but biased at finite N "
                         "(a ratio or normalisation estimated from the same samples)")
            comps.append("1/N")
        elif tr["constant_significant"] and not tr["inverse_significant"]:
            parts.append(f"independent of spp ({tr['constant']:+.3g} at every sample count)")
        elif tr["constant_significant"]:
            parts.append("a constant part and a part shrinking like 1/N")
    regs = d.get("regions") or []
    sig = {r["region"]: r for r in regs if r["significant"]}
    if regs:
        by_name = {r["region"]: r for r in regs}
        concentrated = []
        for r in regs:
            other = by_name.get(_complement(r["region"]))
            # the rest is shown free of the region's bias: not significant, and the two differ
            if r["significant"] and other is not None and not other["significant"] and _differs(r, other) \
                    and abs(r["bias"]) > 3 * abs(other["bias"]):
                concentrated.append(r)
        if concentrated:
            c = min(concentrated, key=lambda r: r["pixels"])
            parts.append(f"concentrated in the {c['region']} ({c['pixels']} pixels, {c['bias']:+.3g} relative; the "
                         f"rest {by_name[_complement(c['region'])]['bias']:+.3g}, consistent with the closed form)")
            comps.append(f"region:{c['region']}")
        elif len(sig) == len(regs):
            parts.append("spread over the whole image")
    if "russian-roulette" in comps:
        # the roulette acts on the paths that continue: the techniques differ in how much of a sample passes it
        tech_parts = [p for p in parts if p.startswith(("biased with every sampling technique", "biased with BSDF",
                                                        "biased when lights", "biased only when light and BSDF"))]
        parts = [p for p in parts if p not in tech_parts]
        comps = [c for c in comps if c not in ("shared", "bsdf-sampling", "light-sampling", "mis-weights")]
        if tech_parts:
            parts.append("(the sampling techniques differ only in how much of each sample passes the roulette)")
    region = next((c for c in comps if c.startswith("region:")), None)
    if region and "depth>=1" in comps:
        # in one region, from the camera ray on, whatever the technique: not light transport but where the
        # image is written (a tile, the film, a pixel-dependent bug)
        drop = {i for i, c in enumerate(comps) if c in ("depth>=1", "shared")}
        keep_parts = [p for p in parts if not p.startswith(("biased with every sampling technique",
                                                             "the bias first appears at the camera ray"))]
        comps = [c for i, c in enumerate(comps) if i not in drop]
        parts = keep_parts + ["present from the camera ray on and with every technique, so not in how light is "
                              "transported but in where the image is written (a tile, the film, a pixel-dependent "
                              "step)"]
    if not parts:
        parts.append("no variation isolates the bias" if base.get("status") == "FAIL" else
                     "the case is not biased as rendered here, and no variation is")
    head = "Diagnosis: " if base.get("status") != "FAIL" else "Diagnosis (the case fails: " \
        f"{base['bias']:+.3g} relative): "
    return head + "; ".join(parts) + ".", comps


def _complement(name: str) -> str:
    pairs = {"left half": "right half", "top half": "bottom half", "image border": "image interior",
             "next to region boundaries": "away from region boundaries", "grazing pixels (cos < 0.3)": "frontal pixels"}
    pairs.update({v: k for k, v in pairs.items()})
    if name.endswith("quadrant"):
        return ("outside the " + name) if not name.startswith("outside the ") else name.removeprefix("outside the ")
    return pairs.get(name, "")


def _ordinal(n: int) -> str:
    return {1: "first", 2: "second", 3: "third"}.get(n, f"{n}th")
