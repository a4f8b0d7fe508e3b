"""Who runs on which scene in ``furnace bench``, and why a pair is skipped.

The default contestants are the reference tracer's five classic estimators
(where they apply to the scene) and Mitsuba 3's ``path`` and ``direct``
integrators (where Mitsuba is installed, the scene can be exported, and, for
``direct``, the answer is settled at the first bounce). The skip rules are the
suite's (``harness.suite.applicability``): a bench never times an estimator the
suite would refuse to judge.
"""
from __future__ import annotations

from dataclasses import dataclass

import analytic_scenes as A
from estimators.variants import VARIANTS, applicable

from ..errors import FurnaceError
from ..renderers.spec import RendererSpec
from ..suite.applicability import renderer_skip, skip_reason
from ..suite.cases import Case

__all__ = ["BASE_ESTIMATORS", "Contestant", "contestants", "mitsuba_available"]

BASE_ESTIMATORS = ("uniform", "brdf", "light", "mis-balance", "mis-power")


@dataclass(frozen=True)
class Contestant:
    scene: str
    spec: RendererSpec
    skip: str = ""

    @property
    def name(self) -> str:
        return self.spec.display or self.spec.label


def mitsuba_available() -> bool:
    from importlib.util import find_spec
    return find_spec("mitsuba") is not None


def _default_specs(mitsuba: bool) -> list[RendererSpec]:
    specs = [RendererSpec.parse(f"reference:{v}") for v in BASE_ESTIMATORS]
    if mitsuba and mitsuba_available():
        specs += [RendererSpec.parse("mitsuba:path"), RendererSpec.parse("mitsuba:direct")]
    return specs


def contestants(scenes, specs=None, *, size: int, mitsuba: bool = True) -> list[Contestant]:
    """Every (scene, renderer) of a bench, in scene order, each with its skip reason ('' runs)."""
    names = list(scenes) if scenes else A.names()
    for n in names:
        try:
            A.get(n)
        except A.UnknownSceneError as e:
            raise FurnaceError(str(e)) from None
    default = not specs
    specs = list(specs) if specs else _default_specs(mitsuba)
    out = []
    for n in names:
        scene = A.get(n).scene(size, size)
        row = [_judge(n, scene, spec, size) for spec in specs]
        if default and "sphere-light" in A.get(n).tags:
            # Mitsuba samples a sphere light by its solid angle; ours by area unless asked
            row.append(_judge(n, scene, RendererSpec.parse("reference:mis-power-solid-angle"), size))
        if default and not any(c.spec.adapter.capabilities.theory and not c.skip for c in row):
            # none of the classic estimators has finite variance here (a closed furnace near
            # albedo 1 with the throughput RR rule): RR with q = albedo bounds the second moment
            row += [_judge(n, scene, RendererSpec.parse(f"reference:{v}-rr-albedo"), size)
                    for v in BASE_ESTIMATORS]
        out += row
    return out


def _judge(n, scene, spec, size) -> Contestant:
    why = ""
    cfg = spec.config()
    if cfg is not None:
        ok, why = applicable(scene, cfg)
        why = "" if ok else why
    why = why or renderer_skip(n, scene, spec) or skip_reason(Case(n, spec, ("unbiased",), size), scene)
    return Contestant(n, spec, why)


def theory_variant(spec: RendererSpec) -> str | None:
    """The catalogue's name for the estimator's closed-form variance, where it has one."""
    name = spec.adapter.estimator_name(spec)
    return name if name is not None and not spec.options and name in VARIANTS else None
