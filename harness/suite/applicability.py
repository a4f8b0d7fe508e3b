"""What theory and the renderer make testable, decided before anything renders.

Exactness (zero variance) and finite variance come from
:mod:`estimators.theory`; this module turns them into each case's checks and
skips, and knows which scenes a renderer cannot render or express.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

import analytic_scenes as A
from analytic_scenes import export as X
from estimators import applicable
from estimators.theory import exact, finite_variance, has_delta, single_bounce

from ..spec import RendererSpec

__all__ = ["auto_checks", "exact_by_theory", "renderer_skip", "skip_reason", "theory_config", "reference_for"]


def _config(variant: str):
    return RendererSpec.parse(f"reference:{variant}").config()


def exact_by_theory(scene: str, variant: str) -> bool:
    """Whether theory says the reference variant (options included) is exact on a catalogue
    scene: :func:`estimators.theory.exact` on the scene's structure."""
    return exact(A.get(scene).scene(), _config(variant))[0]


def auto_checks(scene: str, variant: str) -> tuple:
    """The checks of a reference-tracer case: unbiasedness and pixels, the variance against
    its closed form where the catalogue has one, and only zero variance where theory says the
    estimator is exact."""
    if exact_by_theory(scene, variant):
        return ("zero-variance",)
    out = ["unbiased", "pixels"]
    if variant.split("?")[0] in A.get(scene).variances and "?" not in variant:
        out.append("variance")
    return tuple(out)


def renderer_skip(scene_name: str, scene, spec: RendererSpec) -> str:
    """Why ``spec`` cannot be judged on this scene before rendering ('' if it can): a scene the
    renderer's input format cannot express, or an answer its integrator cannot reach."""
    exported = spec.kind == "mitsuba" or (spec.kind == "cmd" and spec.scene_format == "mitsuba-xml")
    if exported:
        try:
            X.to_mitsuba_xml(scene, pixel_filter=spec.pixel_filter)
        except X.UnsupportedExport as e:
            return f"not expressible for this renderer: {e}"
    if spec.kind == "cycles":
        return _cycles_skip(scene)
    if spec.kind != "mitsuba":
        return ""
    if spec.name == "direct":
        if not single_bounce(scene):
            return "direct lighting only: this scene's answer needs more than one bounce"
        if spec.option("bsdf_samples") == 0 and has_delta(scene):
            return "emitter samples only: light sampling cannot reach light through a delta (mirror) lobe"
    elif spec.name == "ptracer" and has_delta(scene):
        return "a light tracer cannot connect to a pinhole camera through a delta lobe the camera sees"
    return ""


def _cycles_skip(scene) -> str:
    """What the Cycles adapter cannot build faithfully (see harness/renderers/cycles.py)."""
    def leaves(m):
        return [x for c in m.components for x in leaves(c)] if m.kind == "mixture" else [m]
    ms = [x for o in scene.objects for x in leaves(o.material)]
    if any(m.kind == "phong" for m in ms):
        return "Cycles has no Phong BSDF"
    if any(m.kind == "roughconductor" and m.shadowing != "correlated" for m in ms):
        return ("Cycles' GGX has the height-correlated Smith G, this scene's the separable one "
                "(ggx-correlated-furnace is the same test in Cycles' convention)")
    return ""


def theory_config(spec: RendererSpec):
    """An EstimatorConfig with the same path-sampling and RR behaviour as the renderer, where
    known: the reference tracer's own; Mitsuba's ``path``/``ptracer`` use BSDF sampling with the
    throughput RR rule q = min(max beta, 0.95) from ``rr_depth`` (default 5)."""
    cfg = spec.config()
    if cfg is not None:
        return cfg
    if spec.kind == "mitsuba" and spec.name in ("path", "ptracer"):
        return _config("mis-power").replace(rr_depth=int(spec.option("rr_depth", 5)))
    return None


def _closed(scene) -> bool:
    return any(o.shape.kind == "sphere" and o.shape.inward for o in scene.objects)


def skip_reason(case, scene) -> str:
    """Why a case cannot be judged, from theory and the estimator ('' if it can)."""
    if case.depth is not None and getattr(A.get(case.scene), "closed_form", True):
        e = A.get(case.scene)
        if e.truncated is None and not single_bounce(scene):
            return f"no closed form for paths of at most {case.depth} vertices is known for this scene"
    cfg = case.spec.config()
    if cfg is None:
        tc = theory_config(case.spec)
        if tc is not None:
            ok, why = finite_variance(scene, tc)
            if not ok:
                return why + " (Mitsuba's RR rule; the batch-means test is not calibrated)"
        return ""
    e = A.get(case.scene)
    if cfg.rr == "none" and _closed(scene) and e.truncated is None:
        return "paths never escape a closed scene and no truncated closed form is known"
    ok, why = applicable(scene, cfg)
    if not ok:
        return why
    if cfg.kernel == "fast":
        from estimators.compiled import compile_scene
        from estimators.fast import ineligible
        why = ineligible(compile_scene(scene), cfg)
        if why:
            return f"kernel=fast cannot render this scene: {why}"
    ok, why = finite_variance(scene, cfg)
    if not ok and any(c in case.checks for c in ("unbiased", "pixels", "variance", "convergence")):
        return why + " (the batch-means test is not calibrated)"
    return ""


ESTIMATE_SPP = 256
"""spp of the estimate that stands in for a user scene's missing closed form (its scale only: it
sets the relative units of the plan and of the images; the two-sample test judges)."""


def truncated_reference(entry, scene, ref, depth: int, measurement):
    """The closed form for paths of at most ``depth`` vertices (Russian roulette does not change
    it), or None where none is known: the catalogue's own (the closed furnaces), or for a scene
    whose answer is settled at the first scattering vertex (:func:`single_bounce`), the directly
    seen emission at one vertex and the whole answer from two on."""
    if entry.truncated is not None:
        return replace(ref, value=entry.truncated(scene, depth))
    if single_bounce(scene):
        if depth >= 2:
            return ref
        em = entry.emission_reference(scene, measurement)
        return replace(ref, value=em.value, mask=ref.mask & em.mask)
    return None


def reference_for(entry, scene, cfg, pixel_filter: str = "box", depth: int | None = None):
    """The closed form an estimator must match: the pixel measurement it
    uses, truncated at max_depth for estimators without RR where known. A user scene has none: an
    estimate by our tracer (``ESTIMATE_SPP``, fixed seed) gives the scale, and every pixel counts.
    Another renderer's pixels are measured through its ``pixel_filter``."""
    if not getattr(entry, "closed_form", True):
        from ..renderers import make_renderer
        mean = make_renderer("reference:mis-power").render(scene, ESTIMATE_SPP, 20261216).mean
        return A.Reference(np.asarray(mean, float), np.ones(mean.shape[:2], bool), "estimate")
    measurement = cfg.pixel if cfg is not None else pixel_filter
    ref = entry.reference(scene, measurement)
    if depth is not None:
        got = truncated_reference(entry, scene, ref, depth, measurement)
        if got is None:
            raise ValueError(f"{entry.name} has no closed form truncated at {depth} vertices")
        return got
    if cfg is not None and cfg.rr == "none" and entry.truncated is not None:
        ref = replace(ref, value=entry.truncated(scene, cfg.max_depth))
    return ref
