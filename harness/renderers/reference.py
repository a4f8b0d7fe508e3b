"""The project's own NumPy tracer behind the renderer protocol: ``reference:<variant>[?key=value&...]``,
the variant one of :mod:`estimators.variants` and the options fields of its ``EstimatorConfig``.

Its batches carry per-sample moments and a sample audit, its pixels are independent (a box, or
the pixel's centre with ``pixel=center``), a seed reproduces it, and theory knows its estimators
(:mod:`estimators.theory`): it is the adapter whose cases run theory's checks too.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

import analytic_scenes as A
from estimators import EstimatorConfig, get_variant
from estimators.render import render_sums
from estimators.theory import exact, finite_variance

from ..batch import Batch
from ..errors import FurnaceError
from .base import DEPTHS, PICKS, ROULETTE_DEPTH, TECHNIQUES, Adapter, Capabilities, Variation, _cannot

__all__ = ["ReferenceRenderer", "ADAPTER"]


class ReferenceRenderer:
    """``render(scene, spp, seed) -> Batch`` with a named variant or a config."""

    def __init__(self, variant: str | EstimatorConfig = "mis-power", **overrides):
        self.config = get_variant(variant) if isinstance(variant, str) else variant
        if overrides:
            self.config = self.config.replace(**overrides)
        self.name = f"reference:{variant}" if isinstance(variant, str) else "reference:custom"

    def render(self, scene, spp: int, seed: int) -> Batch:
        if isinstance(spp, bool) or not isinstance(spp, (int, np.integer)) or spp < 1:
            raise ValueError(f"spp must be an integer >= 1, got {spp!r}")
        t0 = time.perf_counter()
        s1, s2, s3, audit, truncated, kernel = render_sums(scene, self.config, int(spp), int(seed))
        return Batch(mean=s1 / spp, spp=int(spp), seed=int(seed), seconds=time.perf_counter() - t0,
                     second_moment=s2 / spp, third_moment=s3 / spp, nonfinite=audit.nonfinite,
                     meta={"renderer": self.name, "truncated_paths": truncated, "kernel": kernel,
                           "samples": audit.as_dict()})


def _closed(scene) -> bool:
    return any(o.shape.kind == "sphere" and o.shape.inward for o in scene.objects)


class ReferenceAdapter(Adapter):
    kind = "reference"
    title = "our tracer"
    written = "reference:<variant>[?key=value&...]"
    usage = "reference:"
    capabilities = Capabilities(moments=True, audit=True, independent_pixels=True, parallel=True, splittable=True,
                                reproducible="by construction", pixel_filters="box", cost="samples", theory=True)

    def default_name(self) -> str:
        return "mis-power"

    def label(self, spec) -> str:
        return spec.text.removeprefix("reference:")

    def group(self, spec) -> str:
        return "reference tracer"

    def check_pixel_filter(self, pf) -> None:
        if pf.text != "box":
            raise FurnaceError("the reference tracer measures pixels with a box (or pixel=center): it takes no "
                               f"--pixel-filter, got {pf.text}")

    def make(self, spec):
        r = ReferenceRenderer(spec.config())
        r.name = spec.text
        return r

    def estimator_config(self, spec):
        from estimators import ConfigError, UnknownVariantError
        try:
            return get_variant(spec.name).replace(**spec.typed_options()) if spec.options else get_variant(spec.name)
        except (UnknownVariantError, ConfigError) as e:
            raise FurnaceError(str(e)) from None
        except TypeError as e:
            raise FurnaceError(f"bad reference renderer option in {spec.text!r}: {e}") from None

    def estimator_name(self, spec) -> str:
        return spec.name

    def default_checks(self, scene_name: str, spec) -> tuple:
        """Unbiasedness and pixels, the variance against its closed form where the catalogue has
        one (for the variant as named, without options), and only zero variance where theory
        says the estimator is exact."""
        e = A.get(scene_name)
        if exact(e.scene(), spec.config())[0]:
            return ("zero-variance",)
        variant = self.label(spec) or spec.name
        out = ["unbiased", "pixels"]
        if variant.split("?")[0] in e.variances and "?" not in variant:
            out.append("variance")
        return tuple(out)

    def estimator_skip(self, entry, scene, spec, finite_needed: bool) -> str:
        from estimators import applicable
        cfg = spec.config()
        if cfg.rr == "none" and _closed(scene) and entry.truncated is None:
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
        if not ok and finite_needed:
            return why + " (the batch-means test is not calibrated)"
        return ""

    def with_tracer_options(self, spec, options: dict):
        # (shown under the estimator's own name: a stress summary groups a sweep by it)
        return replace(spec.with_options(**options), display=spec.display)

    def vary(self, axis: str, spec, ctx):
        cfg = spec.config()
        if axis == "depth":
            return [Variation(f"max_depth {d}", spec.with_options(max_depth=d), f"max_depth {d}", d, d) for d in DEPTHS]
        if axis == "technique":
            two = {"max_depth": 2} if ctx.truncatable else {}
            at = " at max_depth 2" if ctx.truncatable else ""
            out = []
            for name, emission in (("bsdf", "implicit"), ("light", "explicit"), ("mis", "mis")):
                sp = spec.with_options(emission=emission, **two,
                                       **({"direction": "brdf"} if cfg.direction == "light" else {}))
                out.append(Variation(TECHNIQUES[name] + at, sp, TECHNIQUES[name], name, two.get("max_depth")))
            return out
        if axis == "roulette" and cfg.rr != "none":
            d = ROULETTE_DEPTH
            return [Variation(f"Russian roulette ({cfg.rr}) at max_depth {d}", spec.with_options(max_depth=d),
                              f"RR on, max_depth {d}", "on", d),
                    Variation(f"no Russian roulette at max_depth {d}", spec.with_options(rr="none", max_depth=d),
                              f"RR off, max_depth {d}", "off", d)]
        if axis == "light-selection" and ctx.lights >= 2:
            emission = cfg.emission if cfg.emission != "implicit" else "mis"
            return [Variation(f"lights: {PICKS[p]}", spec.with_options(light_pick=p, emission=emission), f"lights {p}", p)
                    for p in ("uniform", "power", "all")]
        if axis == "precision":
            return [Variation(dt, spec.with_options(dtype=dt), dt, dt) for dt in ("float64", "float32")]
        if axis == "sampler":
            return "our tracer draws independent uniforms only"
        return _cannot(axis, spec, ctx)


ADAPTER = ReferenceAdapter()
