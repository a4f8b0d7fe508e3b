"""What theory and the renderer make testable, decided before anything renders.

Exactness (zero variance) and finite variance come from :mod:`estimators.theory`;
what a renderer cannot render or express, and which checks its cases run, from its
adapter (``spec.adapter``); this module turns them into each case's skips and the
closed form it must match.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

import analytic_scenes as A
from estimators.theory import exact, single_bounce

from ..renderers.spec import RendererSpec
from .registry import needs_finite_variance

__all__ = ["exact_by_theory", "renderer_skip", "skip_reason", "reference_for", "truncated_reference"]


def exact_by_theory(scene: str, variant: str) -> bool:
    """Whether theory says the reference variant (options included) is exact on a catalogue
    scene: :func:`estimators.theory.exact` on the scene's structure."""
    return exact(A.get(scene).scene(), RendererSpec.parse(f"reference:{variant}").config())[0]


def renderer_skip(scene_name: str, scene, spec: RendererSpec) -> str:
    """Why ``spec`` cannot be judged on this scene before rendering ('' if it can): a scene the
    renderer's input cannot express, or an answer its integrator cannot reach (its adapter's
    rules, ``Adapter.expressible``)."""
    return spec.adapter.expressible(scene, spec)


def skip_reason(case, scene) -> str:
    """Why a case cannot be judged ('' if it can): a truncated closed form the scene lacks, then
    the estimator's own rules (``Adapter.estimator_skip``: an infinite variance, a configuration
    that cannot render the scene)."""
    e = A.get(case.scene)
    if case.depth is not None and e.closed_form:
        if e.truncated is None and not single_bounce(scene):
            return f"no closed form for paths of at most {case.depth} vertices is known for this scene"
    return case.spec.adapter.estimator_skip(e, scene, case.spec, needs_finite_variance(case.checks))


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


def reference_for(entry, scene, cfg, pixel_filter: str = "box", depth: int | None = None, part: str = "all"):
    """The closed form an estimator must match: the pixel measurement it
    uses, truncated at max_depth for estimators without RR where known. A user scene has none: an
    estimate by our tracer (``ESTIMATE_SPP``, fixed seed) gives the scale, and every pixel counts.
    Another renderer's pixels are measured through its ``pixel_filter``. ``part``: what the
    renderer draws of the answer (``Adapter.answer``): "all", or "indirect", the answer less the
    emission the camera sees directly (a light tracer that never connects an emitter's own points
    to the camera), in the pixels where both are exact."""
    if part not in ("all", "indirect"):
        raise ValueError(f"unknown part of the answer {part!r}")
    ref = _reference(entry, scene, cfg, pixel_filter, depth)
    if part == "indirect" and entry.closed_form:
        em = entry.emission_reference(scene, cfg.pixel if cfg is not None else pixel_filter)
        ref = replace(ref, value=ref.value - em.value, mask=ref.mask & em.mask)
    return ref


def _reference(entry, scene, cfg, pixel_filter, depth):
    if not entry.closed_form:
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
