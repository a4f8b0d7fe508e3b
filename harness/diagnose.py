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
from .renderers.base import DEPTHS, DiagnoseContext, Variation
from .renderers.spec import RendererSpec
from .stats import multiple
from .stats.distributions import norm_sf
from .suite import Case
from .suite.applicability import renderer_skip

__all__ = ["AXES", "Step", "plan_diagnosis", "analyse", "conclude", "command_for", "DEPTHS", "SPPS"]

AXES = ("depth", "technique", "roulette", "light-selection", "precision", "sampler", "engine", "sample-count", "region")
SPPS = (4, 32, 256)


@dataclass(frozen=True)
class Step:
    axis: str
    label: str
    case: Case
    value: object = None


def _lights(scene) -> int:
    return sum(o.emitter is not None for o in scene.objects) + len(scene.point_lights)


def plan_diagnosis(spec: RendererSpec, scene_name: str, size: int, axes=AXES) -> tuple[Case, list, dict]:
    """(the base case, the steps, {axis: why it was not run}). The renderer's adapter varies it
    along each axis it offers (``Adapter.vary``); depth and roulette need a closed form truncated
    at a path depth, and sample-count and region are the same for every renderer."""
    e = A.get(scene_name)
    if not e.closed_form:
        raise FurnaceError(f"{scene_name} has no closed form: diagnose needs a catalogue scene")
    scene = e.scene(size, size)
    why = renderer_skip(scene_name, scene, spec)
    if why:
        raise FurnaceError(f"{spec.text} cannot be judged on {scene_name}: {why}")
    base = Case(scene_name, spec, ("unbiased", "pixels"), size, label=f"{scene_name} / {spec.display or spec.label}")
    ctx = DiagnoseContext(scene, e.truncated is not None or single_bounce(scene), has_delta(scene), _lights(scene))

    def case(v: Variation, spp=None, name=None) -> Case:
        return Case(scene_name, v.spec, ("unbiased",), size, label=f"{scene_name} / {name or v.name}", depth=v.depth,
                    spp=spp)
    steps, skipped = [], {}
    for axis in axes:
        if axis not in AXES:
            raise FurnaceError(f"unknown diagnosis axis {axis!r}; choose from {', '.join(AXES)}")
        if axis == "region":
            continue                  # read off the base case's batches (see _region_tests)
        if axis == "sample-count":
            steps += [Step(axis, f"{n} spp per batch", case(Variation("", spec, f"{n} spp", n), spp=n), n) for n in SPPS]
            continue
        if axis in ("depth", "roulette") and not ctx.truncatable:
            skipped[axis] = "no closed form for truncated paths is known for this scene"
            continue
        got = spec.adapter.vary(axis, spec, ctx)
        if isinstance(got, str):
            skipped[axis] = got
        else:
            steps += [Step(axis, v.label, case(v), v.value) for v in got]
    return base, steps, skipped


def command_for(spec, scene: str, axes=None, seed: int = 0, *, target_bias: float = 0.01, alpha: float = 0.01,
                tolerance: float = 0.0) -> str:
    """The command line that runs (part of) a diagnosis of ``spec`` on ``scene``, with the spec's
    run options (scene format, time limit, filter, independent pixels) and the run's statistics
    (target, alpha, tolerance) where they are not the defaults: the same renderer, judged alike."""
    parts = ["furnace", "diagnose", "--renderer", spec.text, "--scene", scene]
    if spec.pixel_filter != "box":
        parts += ["--pixel-filter", spec.pixel_filter]
    if "scene_format" in spec.adapter.run_options and spec.scene_format != "mitsuba-xml":
        parts += ["--scene-format", spec.scene_format]
    if "timeout" in spec.adapter.run_options and spec.timeout != 600.0:
        parts += ["--timeout", f"{spec.timeout:g}"]
    if spec.independent_pixels and spec.adapter.capabilities.independent_pixels is None:
        parts += ["--independent-pixels"]
    if spec.display != spec._derived_display():
        parts += ["--name", spec.display]
    for flag, v, default in (("--target-bias", target_bias, 0.01), ("--alpha", alpha, 0.01),
                             ("--tolerance", tolerance, 0.0)):
        if v != default:
            parts += [flag, f"{v:g}"]
    if axes:
        parts += ["--axes", *axes]
    if seed:
        parts += ["--seed", str(seed)]
    return shlex.join(parts)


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
    """A paragraph naming the component, from the pattern of the axes; and the components named.
    Each axis says what its pattern shows (``_CLUES``, in order); then a roulette named takes the
    techniques' parts in, and a region from the camera ray on says where the image is written."""
    base = d.get("base") or {}
    if base.get("status") == "PASS" and not any(s["status"] == "biased" for s in d["steps"]) \
            and not any(r.get("significant") for r in d.get("regions") or []):
        return ("Diagnosis: no variation shows a bias, and the case passes as rendered: nothing to localise "
                f"({len(d['steps'])} variations, {d['tests']} tests)."), []
    parts, comps = [], []
    for clue in _CLUES:
        for part, comp in clue(d):
            parts.append(part)
            if comp:
                comps.append(comp)
    parts, comps = _roulette_takes_techniques(parts, comps)
    parts, comps = _region_from_the_camera(parts, comps)
    if not parts:
        parts.append("no variation isolates the bias" if base.get("status") == "FAIL" else
                     "the case is not biased as rendered here, and no variation is")
    head = "Diagnosis: " if base.get("status") != "FAIL" else "Diagnosis (the case fails: " \
        f"{base['bias']:+.3g} relative): "
    return head + "; ".join(parts) + ".", comps


def _seeds_clue(d) -> list:
    if (d.get("seeds") or {}).get("status") == "FAIL":
        return [("the renderer gives the same image for different seeds (" + d["seeds"]["message"] + "): its "
                 "batches are not independent, so no test of it, and no variation, means anything until it uses "
                 "its seed", "seed")]
    return []


def _technique_clue(d) -> list:
    tech = _statuses(_by_axis(d, "technique"))
    if not tech:
        return []
    b = {k for k, v in tech.items() if v == "biased"}
    clean = {k for k, v in tech.items() if v == "unbiased"}
    if b == {"mis"} and {"bsdf", "light"} <= clean:
        return [("biased only when light and BSDF samples are combined: each technique alone is right, so "
                 "the MIS weights are wrong (the two techniques' pdfs disagree for some points)", "mis-weights")]
    if "light" in b and "bsdf" in clean:
        return [("biased when lights are sampled and not with BSDF sampling alone: light sampling (the "
                 "light's pdf, its sample weight, its visibility), or the weight a BSDF-sampled hit of a light "
                 "gets when lights are sampled too (counted twice or not at all)", "light-sampling")]
    if "bsdf" in b and "light" in clean:
        return [("biased with BSDF sampling and not with light sampling alone: BSDF sampling (its pdf or its "
                 "sample weight) or emission found by hitting a light", "bsdf-sampling")]
    if b and b == set(tech) - {k for k, v in tech.items() if v in ("skipped", "failed")}:
        return [("biased with every sampling technique: not in how directions or lights are sampled, but in "
                 "what they share (the BSDF's value, emission, Russian roulette, the camera)", "shared")]
    if not b and clean:
        return [("every technique alone and combined is right at the tested depth", None)]
    return []


def _roulette_clue(d) -> list:
    rr = _statuses(_by_axis(d, "roulette"))
    if rr.get("on") == "biased" and rr.get("off") == "unbiased":
        return [("biased with Russian roulette and right without it: the roulette (its survival probability or "
                 "the division by it)", "russian-roulette")]
    return []


def _depth_clue(d) -> list:
    depth = _by_axis(d, "depth")
    if not depth:
        return []
    first = next((s for s in depth if s["status"] == "biased"), None)
    if first is not None and first["value"] > 1 and not all(
            s["status"] == "unbiased" and _differs(s, first) or (s.get("se") == 0 and s.get("bias") == 0)
            for s in depth if s["value"] < first["value"]):
        return [(f"biased from max_depth {first['value']} on; shorter paths are not shown free of it", None)]
    if first is not None:
        grows = [f"{s['value']}: {s['bias']:+.3g}" for s in depth if s.get("bias") is not None]
        where = "at the camera ray (what is seen directly)" if first["value"] == 1 else \
            f"from vertex {first['value']} on (the {_ordinal(first['value'] - 1)} bounce)"
        return [(f"the bias first appears {where}; by max_depth {', '.join(grows)}", f"depth>={first['value']}")]
    if all(s["status"] == "unbiased" for s in depth):
        return [(f"every depth up to {depth[-1]['value']} vertices is right: the bias needs longer paths", None)]
    return []


def _selection_clue(d) -> list:
    picks = _statuses(_by_axis(d, "light-selection"))
    out = []
    if not picks:
        return out
    bp = {k for k, v in picks.items() if v == "biased"}
    if bp and "all" not in bp and picks.get("all") == "unbiased":
        out.append(("biased only when one light is picked at random: the light-selection probability (in the "
                    "sample's weight or in the MIS weights)", "light-selection"))
    if picks.get("tree") == "biased" and picks.get("power") == "unbiased":
        out.append(("biased only with Cycles' light tree: the probability with which the tree picks a light "
                    "(in the sample's weight or in the MIS weight of a BSDF-sampled hit of it)", "light-tree"))
    return out


def _sampler_clue(d) -> list:
    pats = _statuses(_by_axis(d, "sampler"))
    bad = sorted(k for k, v in pats.items() if v == "biased")
    if bad and any(v == "unbiased" for v in pats.values()):
        return [(f"biased only with the sample pattern {', '.join(p.lower() for p in bad)}: its samples are "
                 "not uniform and independent enough for this integrand (a correlation between the dimensions "
                 "of a path, e.g. from one bounce to a later one)", "sampler")]
    return []


def _engine_clue(d) -> list:
    engines = _statuses(_by_axis(d, "engine"))
    bad = sorted(k for k, v in engines.items() if v == "biased")
    good = sorted(k for k, v in engines.items() if v == "unbiased")
    if bad and good:
        return [(f"biased with the {', '.join(bad)} engine and not with {', '.join(good)} on the same scene: in what "
                 f"the {', '.join(bad)} algorithm does differently (its connections, its light paths, its weights)",
                 "engine:" + ",".join(bad))]
    return []


def _precision_clue(d) -> list:
    prec = _statuses(_by_axis(d, "precision"))
    if prec.get("float32") == "biased" and prec.get("float64") == "unbiased":
        return [("biased in float32 only: precision (ray offsets, cancellation, a pdf that rounds)", "float32")]
    return []


def _trend_clue(d) -> list:
    tr = d.get("trend")
    if not tr:
        return []
    if tr["inverse_significant"] and not tr["constant_significant"]:
        return [("the bias shrinks like 1/N with the samples per batch: consistent but biased at finite N "
                 "(a ratio or normalisation estimated from the same samples)", "1/N")]
    if tr["constant_significant"] and not tr["inverse_significant"]:
        return [(f"independent of spp ({tr['constant']:+.3g} at every sample count)", None)]
    if tr["constant_significant"]:
        return [("a constant part and a part shrinking like 1/N", None)]
    return []


def _region_clue(d) -> list:
    regs = d.get("regions") or []
    if not regs:
        return []
    sig = {r["region"]: r for r in regs if r["significant"]}
    by_name = {r["region"]: r for r in regs}
    concentrated = []
    for r in regs:
        other = by_name.get(_complement(r["region"]))
        # the rest is shown free of the region's bias: not significant, the two differ, and the rest's
        # bias is bounded (CONTRAST_Z standard errors) below a third of the region's: a rest that is
        # merely not significant, with too few samples to say more, does not confine the bias
        if r["significant"] and other is not None and not other["significant"] and _differs(r, other) \
                and other.get("se") is not None \
                and abs(other["bias"]) + CONTRAST_Z * other["se"] < abs(r["bias"]) / 3:
            concentrated.append(r)
    if concentrated:
        c = min(concentrated, key=lambda r: r["pixels"])
        return [(f"concentrated in the {c['region']} ({c['pixels']} pixels, {c['bias']:+.3g} relative; the "
                 f"rest {by_name[_complement(c['region'])]['bias']:+.3g}, consistent with the closed form)",
                 f"region:{c['region']}")]
    if len(sig) == len(regs):
        return [("spread over the whole image", None)]
    return []


_CLUES = (_seeds_clue, _technique_clue, _roulette_clue, _depth_clue, _selection_clue, _sampler_clue,
          _engine_clue, _precision_clue, _trend_clue, _region_clue)
"""What each axis's pattern says, in the order the conclusion says it."""

_TECHNIQUE_PARTS = ("biased with every sampling technique", "biased with BSDF", "biased when lights",
                    "biased only when light and BSDF")


def _roulette_takes_techniques(parts: list, comps: list) -> tuple[list, list]:
    """The roulette acts on the paths that continue: with it named, the techniques differ only in
    how much of a sample passes it."""
    if "russian-roulette" not in comps:
        return parts, comps
    tech_parts = [p for p in parts if p.startswith(_TECHNIQUE_PARTS)]
    parts = [p for p in parts if p not in tech_parts]
    comps = [c for c in comps if c not in ("shared", "bsdf-sampling", "light-sampling", "mis-weights")]
    if tech_parts:
        parts.append("(the sampling techniques differ only in how much of each sample passes the roulette)")
    return parts, comps


def _region_from_the_camera(parts: list, comps: list) -> tuple[list, list]:
    """In one region, from the camera ray on, whatever the technique: not light transport but where
    the image is written (a tile, the film, a pixel-dependent bug)."""
    region = next((c for c in comps if c.startswith("region:")), None)
    if not (region and "depth>=1" in comps):
        return parts, comps
    comps = [c for c in comps if c not in ("depth>=1", "shared")]
    parts = [p for p in parts if not p.startswith(("biased with every sampling technique",
                                                   "the bias first appears at the camera ray"))]
    return parts + ["present from the camera ray on and with every technique, so not in how light is "
                    "transported but in where the image is written (a tile, the film, a pixel-dependent "
                    "step)"], comps


def _complement(name: str) -> str:
    pairs = {"left half": "right half", "top half": "bottom half", "image border": "image interior",
             "next to region boundaries": "away from region boundaries", "grazing pixels (cos < 0.3)": "frontal pixels"}
    pairs.update({v: k for k, v in pairs.items()})
    if name.endswith("quadrant"):
        return ("outside the " + name) if not name.startswith("outside the ") else name.removeprefix("outside the ")
    return pairs.get(name, "")


def _ordinal(n: int) -> str:
    return {1: "first", 2: "second", 3: "third"}.get(n, f"{n}th")
