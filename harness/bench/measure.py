"""Timed renders for ``furnace bench``: interleaved rounds over a ladder of sample counts.

For each scene, every contestant renders the same ladder of spp (a factor 4
apart) once per round, and the rounds alternate the contestants (rotating
their order), so the machine's slow drift in speed falls on all of them alike
and per-round ratios cancel it. Before the rounds each contestant renders once
untimed (imports, Mitsuba's JIT compilation, the worker processes' first
call) and once more to size its ladder from the budget.

The reference tracer renders on all workers: each process traces its share of
the spp with its own seed and the per-pixel moments are merged, so it uses the
same cores as Mitsuba's thread pool. Another renderer is called as the suite
calls it. Times are wall-clock seconds around the whole call.
"""
from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

import analytic_scenes as A

from ..batch import Batch
from ..errors import FurnaceError
from ..renderers import make_renderer
from ..runner import batch_seeds, case_key, default_signals, kill_pool
from ..renderers.spec import RendererSpec
from ..suite.applicability import reference_for

__all__ = ["Trace", "measure", "relative_errors", "PILOT_SPP", "MIN_TOP", "MAX_TOP", "RUNGS", "MEASURE_ERROR",
           "MEASURE_MARGIN", "top_for_error"]

PILOT_SPP = 16
MIN_TOP, MAX_TOP = 64, 1 << 18
RUNGS = 5
"""Rungs of the ladder: the top spp and up to four below it, each a quarter of the next."""
MEASURE_ERROR = 0.01
"""The relative RMSE whose time the bench measures rather than extrapolates, where one render at
the spp that reaches it takes at most the measure cap (``furnace bench --measure-cap``)."""
MEASURE_MARGIN = 2.0
"""The top rung is sized for this many times the spp the pilot predicts for MEASURE_ERROR (the
pilot's variance comes from 16 spp: the measured curve must cross the error, not stop short)."""


def top_for_error(v: float, per_spp: float, cap: float, error: float = MEASURE_ERROR,
                  overhead: float = 0.0) -> int | None:
    """The top rung at which a contestant of per-sample relative variance ``v`` (``per_spp``
    seconds a spp, ``overhead`` seconds a call) reaches relative RMSE ``error`` with MEASURE_MARGIN
    to spare, if one render there takes at most ``cap`` seconds (else None: its time to ``error``
    is extrapolated)."""
    if not (math.isfinite(v) and v > 0 and cap > 0):
        return None
    top = max(MIN_TOP, int(math.ceil(MEASURE_MARGIN * v / (error * error))))
    return top if overhead + top * per_spp <= cap and top <= MAX_TOP else None


@dataclass
class Trace:
    """One contestant's measurements on one scene: ``seconds``, ``mse``, ``bias`` are
    (rounds, rungs); ``moment_var`` (rounds,) the top rung's per-sample variance from the
    renderer's moments (None for image-only renderers); ``top`` the top rung's batches."""
    scene: str
    spec: RendererSpec
    rungs: list = field(default_factory=list)
    seconds: list = field(default_factory=list)
    mse: list = field(default_factory=list)
    bias: list = field(default_factory=list)
    moment_var: list = field(default_factory=list)
    top: list = field(default_factory=list)
    seeds: list = field(default_factory=list)
    error: str = ""
    meta: dict = field(default_factory=dict)
    ref: object = None
    sized_by: str = "by the budget"
    """What sized the ladder's top: the budget's share, or the spp that reaches MEASURE_ERROR."""


def relative_errors(b: Batch, ref) -> tuple[float, float, float | None]:
    """(mean squared relative error, mean relative error, mean relative per-sample variance) over
    the reference's exact pixels and its non-zero channels."""
    w = ref.mask[..., None] & (ref.value > 0)
    r = ref.value[w]
    e = (b.mean[w] - r) / r
    var = b.sample_variance()
    mv = float(np.mean(var[w] / (r * r))) if var is not None else None
    return float(np.mean(e * e)), float(np.mean(e)), mv


def _render_part(spec: RendererSpec, scene_name: str, size: int, spp: int, seed: int) -> Batch:
    scene = A.get(scene_name).scene(size, size)
    return make_renderer(spec).render(scene, spp, seed)


def _merge(parts: list, seed: int, seconds: float) -> Batch:
    n = np.array([p.spp for p in parts], float)
    N = int(n.sum())

    def avg(attr):
        xs = [getattr(p, attr) for p in parts]
        return None if any(x is None for x in xs) else sum(k * x for k, x in zip(n, xs)) / N
    return Batch(mean=avg("mean"), spp=N, seed=seed, seconds=seconds, second_moment=avg("second_moment"),
                 third_moment=avg("third_moment"), nonfinite=sum(p.nonfinite for p in parts),
                 meta={**{k: v for k, v in parts[0].meta.items() if k != "samples"}, "parts": len(parts)})


class _Contestant:
    """Renders one contestant: the reference tracer split over the pool, others in-process."""

    def __init__(self, scene_name: str, spec: RendererSpec, size: int, pool, workers: int):
        self.scene_name, self.spec, self.size, self.pool, self.workers = scene_name, spec, size, pool, workers
        self.scene = A.get(scene_name).scene(size, size)
        self.split = spec.adapter.capabilities.splittable and pool is not None and workers > 1
        self.renderer = None if self.split else make_renderer(spec)

    def render(self, spp: int, seed: int) -> tuple[Batch, float]:
        t0 = time.perf_counter()
        if self.split:
            k = min(self.workers, spp)
            shares = [spp // k + (1 if i < spp % k else 0) for i in range(k)]
            subs = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(k)]
            futs = [self.pool.submit(_render_part, self.spec, self.scene_name, self.size, n, sd)
                    for n, sd in zip(shares, subs)]
            parts = [f.result() for f in futs]
            wall = time.perf_counter() - t0
            return _merge(parts, seed, wall), wall
        b = self.renderer.render(self.scene, spp, seed)
        wall = time.perf_counter() - t0
        return b, wall


def _top_to_error(r, ref, wall: float, seed: int, cap: float) -> int | None:
    """:func:`top_for_error` for contestant ``r`` whose pilot took ``wall`` seconds, from a second
    pilot at 4x the spp: the call's overhead apart from its cost per spp (the first pilot's wall
    over 16 spp is mostly overhead), and the variance from four times the samples."""
    b, wall4 = r.render(4 * PILOT_SPP, seed ^ 0xB10D)
    tau = (wall4 - wall) / (3 * PILOT_SPP)
    if tau <= 0:                                 # (timing noise: the larger render's own cost per spp)
        tau = wall4 / (4 * PILOT_SPP)
    mse, _, mv = relative_errors(b, ref)
    return top_for_error(mv if mv is not None else mse * 4 * PILOT_SPP, tau, cap,
                         overhead=max(wall - PILOT_SPP * tau, 0.0))


def _ladder(top: int) -> list[int]:
    out = [top]
    while len(out) < RUNGS and out[-1] // 4 >= 4:
        out.append(out[-1] // 4)
    return sorted(out)


def measure(contestants, *, size: int, rounds: int, budget: float, seed: int, workers: int | None = None,
            observer=None, top_spp: int | None = None, measure_cap: float = 0.0) -> list[Trace]:
    """Render every live contestant: a warm-up, a pilot that sizes its ladder so that its
    rounds take about ``budget`` / (live contestants) seconds, or higher, to where its relative
    RMSE reaches MEASURE_ERROR where one render there takes at most ``measure_cap`` seconds
    (:func:`top_for_error`: that time is then measured, not extrapolated), or the ladder up to
    ``top_spp`` (which makes the renders depend on the seed alone); then ``rounds`` interleaved
    rounds of the ladder. A renderer that fails is recorded with its one-line error and the others
    go on."""
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    live = [c for c in contestants if not c.skip]
    if not live:
        raise FurnaceError("nothing to bench: every (scene, renderer) pair is skipped")
    share = budget / len(live)
    traces: list[Trace] = []
    pool = (ProcessPoolExecutor(workers, initializer=default_signals)
            if workers > 1 and any(c.spec.adapter.capabilities.splittable for c in live) else None)
    try:
        by_scene: dict[str, list] = {}
        for c in live:
            by_scene.setdefault(c.scene, []).append(c)
        plan = []
        for scene_name, cs in by_scene.items():
            entry = A.get(scene_name)
            runs = []
            for c in cs:
                tr = Trace(scene_name, c.spec)
                traces.append(tr)
                try:
                    r = _Contestant(scene_name, c.spec, size, pool, workers)
                    r.render(PILOT_SPP, seed ^ 0x5EED)                      # warm-up, untimed
                    _, wall = r.render(PILOT_SPP, seed ^ 0xB10C)            # pilot: sizes the ladder
                except FurnaceError as e:
                    tr.error = str(e)
                    continue
                tr.ref = reference_for(entry, r.scene, c.spec.config())
                per = max(wall / PILOT_SPP, 1e-9)
                by_budget = 4 ** int(math.floor(math.log(max(0.75 * share / rounds / per, 1.0), 4)))
                top = top_spp or int(min(max(by_budget, MIN_TOP), MAX_TOP))
                if not top_spp and measure_cap > 0:
                    try:
                        want = _top_to_error(r, tr.ref, wall, seed, measure_cap)
                    except FurnaceError as e:
                        tr.error = str(e)
                        continue
                    if want is not None and want > top:
                        top, tr.sized_by = want, "to its 1% error"
                tr.rungs = _ladder(int(top))
                runs.append((tr, r))
            plan.append((entry, runs))
        total = sum(rounds * len(tr.rungs) for _, runs in plan for tr, _ in runs)
        if observer is not None:
            observer.start("bench", total)
        for entry, runs in plan:
            for rnd in range(rounds):
                order = runs[rnd % len(runs):] + runs[:rnd % len(runs)] if runs else []
                for tr, r in order:
                    if tr.error:
                        continue
                    key = case_key(tr.scene, tr.spec.text, size)
                    seeds = batch_seeds(seed, key, f"bench{rnd}", len(tr.rungs))
                    row_s, row_m, row_b = [], [], []
                    for spp, sd in zip(tr.rungs, seeds):
                        try:
                            b, wall = r.render(spp, sd)
                        except FurnaceError as e:
                            tr.error = str(e)
                            break
                        if b.nonfinite:
                            tr.error = f"{b.nonfinite} non-finite samples at {spp} spp, seed {sd}"
                            break
                        mse, bias, mv = relative_errors(b, tr.ref)
                        row_s.append(wall), row_m.append(mse), row_b.append(bias)
                        if spp == tr.rungs[-1]:
                            tr.moment_var.append(mv)
                            tr.top.append(b)
                            tr.seeds.append(sd)
                            tr.meta = {k: v for k, v in b.meta.items() if isinstance(v, (str, int, float))}
                        if observer is not None:
                            observer.advance(_Done(spp * size * size))
                    if tr.error:
                        continue
                    tr.seconds.append(row_s), tr.mse.append(row_m), tr.bias.append(row_b)
    finally:
        if observer is not None:
            observer.close()
        if pool is not None:
            kill_pool(pool)
    return traces


@dataclass(frozen=True)
class _Done:
    paths: int
