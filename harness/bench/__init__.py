"""``furnace bench``: run time against error, efficiency with confidence intervals, and
which estimator reaches a given error soonest on each scene.

``contestants`` decides who runs where, ``measure`` renders the interleaved
rounds, ``analysis`` turns them into the answers. :func:`run_bench` returns one
JSON-ready dict (the report and the console read it; see ``analysis`` for every
definition).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

from ..renderers import ADAPTERS
from .analysis import BUDGETS, ERRORS, finish, rank, summarise, theory_checks
from .contestants import BASE_ESTIMATORS, Contestant, contestants, mitsuba_available
from .machine import machine
from .measure import measure

__all__ = ["BenchSettings", "run_bench", "contestants", "Contestant", "BASE_ESTIMATORS", "machine",
           "mitsuba_available"]

FORMAT = "furnace-bench/1"


@dataclass(frozen=True)
class BenchSettings:
    scenes: tuple | None = None
    specs: tuple | None = None          # RendererSpecs; None: the default contestants
    budget: float = 90.0                # seconds of timed rendering, shared by the live contestants
    rounds: int = 8
    size: int = 16
    seed: int = 0
    alpha: float = 0.01
    mitsuba: bool = True
    workers: int | None = None
    spp: int | None = None              # a fixed top rung (renders then depend on the seed alone)
    measure_cap: float = 1.0            # seconds a render up to which the ladder reaches a 1% error

    def to_dict(self) -> dict:
        return {"scenes": list(self.scenes) if self.scenes else None,
                "renderers": [s.text for s in self.specs] if self.specs else None, "budget": self.budget,
                "rounds": self.rounds, "size": self.size, "seed": self.seed, "alpha": self.alpha,
                "mitsuba": self.mitsuba, "workers": self.workers, "spp": self.spp, "errors": list(ERRORS), "budgets": list(BUDGETS),
                "measure_cap": self.measure_cap}


def run_bench(settings: BenchSettings, observer=None) -> dict:
    t0 = time.perf_counter()
    cs = contestants(settings.scenes, settings.specs, size=settings.size, mitsuba=settings.mitsuba)
    traces = measure(cs, size=settings.size, rounds=settings.rounds, budget=settings.budget, seed=settings.seed,
                     workers=settings.workers, observer=observer, top_spp=settings.spp,
                     measure_cap=settings.measure_cap)
    rows = [summarise(tr, alpha=settings.alpha, size=settings.size) for tr in traces]
    finish(rows, alpha=settings.alpha)
    scenes = []
    for name in dict.fromkeys(c.scene for c in cs):
        rs = [r for r in rows if r["scene"] == name]
        scenes.append({"scene": name, "contestants": rs, "ranking": rank(rs, alpha=settings.alpha),
                       "skipped": [{"name": c.name, "renderer": c.spec.text, "reason": c.skip}
                                   for c in cs if c.scene == name and c.skip]})
    # what each backend that ran was (Mitsuba: its variant), under its adapter's key; None where none ran
    backends = {a.environment_key: (a.environment() if any(c.spec.adapter is a and not c.skip for c in cs) else None)
                for a in ADAPTERS.values() if a.environment_key}
    return {"format": FORMAT, "created": time.time(), "settings": settings.to_dict(), "machine": machine(),
            **backends, "scenes": scenes, "theory": theory_checks(rows, alpha=settings.alpha),
            "seconds": time.perf_counter() - t0}
