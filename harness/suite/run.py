"""``run_suite``: pilot, plan, batches, checks, one decision.

Renders each case's pilot, plans its batches (:mod:`.plan`), renders them
(stored at once, resumable), runs the checks (:mod:`.verdict`) and applies
Holm-Bonferroni over every statistical p-value of the run.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from dataclasses import replace

import numpy as np

import analytic_scenes as A

from ..batch import stack
from ..compare import TIME_PROMISE, case_stats, time_pairs_needed
from ..runner import Observer, Runner, Task, batch_seeds
from ..stats import checks
from ..stats.power import bf_quantiles
from ..stats.result import CheckResult
from ..store import RunStore
from .applicability import reference_for, skip_reason
from .budget import BudgetRecord
from .cases import PROFILES
from .images import write_case_images
from . import registry
from .plan import (POWER, RETIME_FACTOR, TIMING_FACTOR, batches_to_reach, budget_groups, expected_rows, fit_budget,
                   level_purpose, level_spp, look_batches, look_variance, obf_spending, pixel_dof, plan_case,
                   replan_batches)
from .settings import Settings
from .verdict import CaseData, Row, Verdict, case_rows, comparison_rows, decide, pair_row, skip_row, write_diagnostics

__all__ = ["run_suite"]

PRECISION_ROUNDS = 6
"""Rounds of batches added for precision (each reads the spread of all batches so far)."""
TIME_ROUNDS = 6
"""Rounds of timing pairs (each reads the spread of all pairs so far)."""
TIME_PAIRS_MAX = 16
"""Timing pairs stop at this multiple of a comparison's main batch pairs."""
BUDGET_RESERVE = 0.1
"""The share of what a --budget has left after the pilots that is kept for the precision rounds
(the full profile adds about 2% more batches there; a case whose spread is far wider than planned,
up to 4x its plan). The Holm threshold stays the whole run's: a case a budget left out and a later
run renders is judged as it would have been."""


def _merge(cases, pairs, comparisons) -> list:
    """One entry per (scene, renderer, size): a case used by a pair and by itself is rendered
    once, with the union of their checks."""
    merged: dict = {}
    for c in list(cases) + [p.lo for p in pairs] + [p.hi for p in pairs] + [x for cp in comparisons for x in cp]:
        if c.key in merged:
            old = merged[c.key]
            merged[c.key] = replace(old, checks=tuple(dict.fromkeys(old.checks + c.checks)))
        else:
            merged[c.key] = c
    return list(merged.values())


def run_suite(cases, pairs=(), comparisons=(), *, settings: Settings, store: RunStore, run_id: str,
              workers: int | None = None, observer: Observer | None = None, diagnostics_dir=None,
              executor=None, ties=(), interleave: bool = False, time_pairs: tuple | None = None,
              budget: float | None = None, announce=None) -> Verdict:
    """Pilot, plan, the main batches with their interim looks, more batches where the final spread
    is wider than planned, the decision, then images and notes. ``executor``: where batches render
    (default: the local process pool of ``workers``). ``ties``: pairs of cases that render the same
    plan (the larger of their two) so that their batches pair up; ``interleave``: each stage's
    tasks ordered by batch index across cases (batch i of every case, then i + 1: what
    ``furnace compare --render`` times as pairs; the side that goes first alternates);
    ``time_pairs``: (Holm threshold, time tolerance) of a comparison of the tied cases: after the
    looks, more interleaved batch pairs, timed only, until their paired time ratio keeps the
    comparison's time promise (:func:`harness.compare.time_pairs_needed`). ``budget``: wall seconds
    the run should fit in (:meth:`_Run.fit_budget`: the cases it cannot verify at the target are
    left out whole, each a SKIP row saying what it would need); ``announce(choice)`` is handed
    that choice (``Verdict.budget``) before any main batch renders."""
    t0 = time.perf_counter()
    run = _Run(settings, Runner(store, run_id, workers=workers, observer=observer, executor=executor),
               _merge(cases, pairs, comparisons), list(pairs), list(comparisons), ties=list(ties),
               interleave=interleave, budgeted=budget is not None)
    try:
        run.pilot_and_plan()
        if budget is not None:
            overhead = run.probe_main()
            run.fit_budget(budget, time.perf_counter() - t0, overhead,
                           None if diagnostics_dir is None else Path(diagnostics_dir) / "budget.json")
            run.deadline = t0 + budget
            b = run.budget
            run.notes.append(f"--budget {budget:g} s: {len(b['verified'])} of {len(b['verified']) + len(b['left_out'])} "
                             f"planned cases verified at the target (predicted {b['predicted_seconds']:.3g} s on "
                             f"{b['workers']} process(es)); {len(b['left_out'])} left out whole, each a SKIP row with what "
                             "it would need")
            if announce is not None:
                announce(b)
        rows = run.main_batches()
        if time_pairs is not None:
            run.time_pairs(*time_pairs)
    finally:
        run.runner.close()                  # (the processes end with the rendering)
    images = {}
    if diagnostics_dir is not None:
        # (absolute: a stored path must not depend on the folder the run was started from)
        rows = write_diagnostics(rows, Path(diagnostics_dir).absolute())
        images = write_case_images(run.cases, run.stacks, run.refs, Path(diagnostics_dir).absolute() / "cases")
    run.notes.append(f"{run.runner.rendered} batches rendered, {run.runner.reused} reused from the run store")
    data = {c.name: (run.stacks[c.key], run.refs[c.key][1]) for c in run.cases if c.key in run.stacks and c.key in run.refs}
    worst = {}
    for r in rows:
        if r.status != "SKIP":
            worst[r.case] = min(worst.get(r.case, "PASS"), r.status, key=("FAIL", "INCONCLUSIVE", "PASS").index)
    stats = {c.name: {**case_stats(c, run.stacks[c.key], run.refs[c.key][1], run.spread_stage(c, rows)),
                      "status": worst.get(c.name, "PASS")}
             for c in run.cases if c.key in run.stacks and c.key in run.refs}
    for c in run.cases:                         # the timing pairs' seconds follow the main batches'
        if c.name in stats and run.time_seconds.get(c.key):
            stats[c.name]["seconds"] += run.time_seconds[c.key]
            stats[c.name]["time_pairs"] = len(run.time_seconds[c.key])
    return Verdict(rows, settings.alpha, settings.target_bias, run_id, time.perf_counter() - t0, run.notes, images, data,
                   stats, run.plan_summary(), run.budget)


def plan_suite(cases, pairs=(), comparisons=(), *, settings: Settings, store: RunStore, run_id: str,
               workers: int | None = None, observer: Observer | None = None, executor=None,
               budget: float | None = None) -> dict:
    """The plan of a run without its main batches: each case's pilot (and timing batch) rendered,
    then ``{"plans": case name -> plan (run.plan_summary), "skips": case name -> reason,
    "threshold": Holm's strictest alpha the plan aims at, "notes": [...]}``; with ``budget``, also
    ``"budget"``: which cases it verifies and what the rest would need (:meth:`_Run.fit_budget`)."""
    t0 = time.perf_counter()
    run = _Run(settings, Runner(store, run_id, workers=workers, observer=observer, executor=executor),
               _merge(cases, pairs, comparisons), list(pairs), list(comparisons), budgeted=budget is not None)
    try:
        run.pilot_and_plan()
        # a renderer whose plan counts samples (ours) has no timing batch: one batch at each case's
        # planned spp times it (a pilot's few samples are mostly the call's overhead)
        probe = [t for c in run.live if c.key in run.plans and c.spec.adapter.capabilities.cost != "measured"
                 for t in run._tasks(c, "timing", 1, run.plans[c.key].spp)]
        t1 = time.perf_counter()
        got = run.runner.run(probe, "timing") if probe else {}
    finally:
        run.runner.close()
    overhead = run.overhead_per_batch(list(got.values()), time.perf_counter() - t1)
    run.timings = {c.key: got.get((c.key, "timing", 0)) for c in run.live}
    summary = run.plan_summary()
    out = {"plans": summary, "skips": {c.name: run.skips[c.key] for c in run.cases if run.skips[c.key]},
           "threshold": settings.alpha / run.m, "notes": run.notes}
    if budget is not None:
        # (the run itself renders the pilots again: they count as spent; --plan's own probe does not)
        run.fit_budget(budget, t1 - t0, overhead)
        out["budget"] = run.budget
    return out


class _Run:
    """One suite run as it goes, keyed by case key: the merged cases, their scenes, skip reasons,
    (entry, reference), pilot stacks and plans; the main batches counted so far, every rendered
    batch, and the stacks the checks used; the notes for the verdict."""

    def __init__(self, settings: Settings, runner: Runner, cases: list, pairs: list, comparisons: list, *,
                 ties=(), interleave: bool = False, budgeted: bool = False):
        self.settings, self.runner, self.cases, self.pairs, self.comparisons = settings, runner, cases, pairs, comparisons
        self.ties, self.interleave = list(ties), interleave
        # (a --budget's clock may cut the precision rounds: a plan from image means alone is fitted at
        # its bound's seconds, Plan.room_seconds)
        self.budgeted = budgeted
        self.prof = PROFILES[settings.profile]
        self.scenes = {c.key: A.get(c.scene).scene(c.size, c.size) for c in cases}
        self.skips, self.refs = {}, {}
        for c in cases:
            self.skips[c.key] = c.skip or skip_reason(c, self.scenes[c.key])
            if not self.skips[c.key]:
                e = A.get(c.scene)
                self.refs[c.key] = e, reference_for(e, self.scenes[c.key], c.spec.config(), c.spec.pixel_filter,
                                                    c.depth, c.spec.adapter.answer(c.spec))
                if not e.closed_form and not np.any(self.refs[c.key][1].value > 0):
                    self.skips[c.key] = ("the scene's answer is zero everywhere (our tracer's estimate of it is black): "
                                         "nothing to verify")
                    del self.refs[c.key]
        self.live = [c for c in cases if not self.skips[c.key]]
        self.m = expected_rows(self.live, pairs, comparisons)
        self.pilots, self.plans, self.notes, self.timings = {}, {}, [], {}
        partial = sorted({c.spec.display or c.spec.label for c in self.live if c.spec.adapter.answer(c.spec) != "all"})
        if partial:
            self.notes.append(f"{', '.join(partial)}: judged against the answer less the emission the camera sees "
                              "directly (what a light tracer draws), in the pixels where both are exact")
        self.batches, self.res, self.stacks = {}, {}, {}
        self.running: set = set()
        self.time_seconds: dict = {}
        self.side = {b.key: 1 for _, b in self.ties}
        self.budget: dict | None = None
        self.deadline = math.inf
        self.replanned: dict = {}
        # per case, the main batches before its precision rounds: the image-mean test's spread comes
        # from them alone where it reads the image means (Stein's two-stage test, precision_rounds)
        self.first_stage: dict = {}
        self.timed_spp: dict = {}      # per case whose cost is measured, the spp its cost was timed at
        self.budget_record = BudgetRecord(None, 0.0)

    def _interleaved(self, tasks: list) -> list:
        """Tasks by batch index across cases; of a tied pair, the side that goes first alternates
        with the index (a machine that slows or speeds within a pair favours neither side)."""
        return sorted(tasks, key=lambda t: (t.idx, self.side.get(t.case_id, 0) ^ (t.idx & 1)))

    def _tasks(self, c, purpose: str, n: int, spp: int, start: int = 0) -> list:
        seeds = batch_seeds(self.settings.seed, c.key, purpose, n)
        return [Task(c.key, purpose, i, c.spec, self.scenes[c.key], spp, seeds[i]) for i in range(start, n)]

    # ---------------------------------------------------------------- pilot and plan
    def pilot_and_plan(self) -> None:
        """Each live case's pilot, and for a renderer whose cost is measured one timing batch at a
        larger spp (its render call's overhead); then its plan, aimed at Holm's strictest threshold."""
        prof, settings = self.prof, self.settings
        tasks = []
        for c in self.live:
            tasks += self._tasks(c, "pilot", prof.pilots(c.spec), prof.pilot_spp)
            if c.spec.adapter.capabilities.cost == "measured":   # (a plan that counts samples needs none: plan.py)
                tasks += self._tasks(c, "timing", 1, TIMING_FACTOR * prof.pilot_spp)
        pil = self.runner.run(tasks, "pilot")
        alpha_thr = settings.alpha / self.m
        two_sample_only = {x.key for ab in self.comparisons for x in ab if not A.get(x.scene).closed_form}
        compared = {x.key for ab in self.comparisons for x in ab}

        def plan(c):
            target = c.target or settings.tolerance or settings.target_bias
            if c.key in two_sample_only:     # a scene without closed form: its Welch test carries both sides'
                target /= math.sqrt(2.0)     # variances; each side plans for half of the squared target
            # the plan's 99% margin where no precision rounds follow: with a tolerance (its promise reads
            # the bias) and for the consistency ladder (its limit's spread is not a bias row's)
            margin = settings.tolerance > 0 or any(registry.get(n).bias_unit == "relative-limit" for n in c.checks)
            timing = [b for b in (pil.get((c.key, "timing", i)) for i in range(3)) if b is not None]
            self.timed_spp[c.key] = max((b.spp for b in timing), default=None)
            p = plan_case(c, self.pilots[c.key], timing or None, self.refs[c.key][1], prof,
                          alpha_thr, target, margin=margin, bounded=c.spp is not None)
            if c.spp is not None:            # a fixed spp (furnace diagnose's sample-count axis)
                p = replace(p, spp=c.spp, capped=False, set_by="fixed spp")
            if p.batches < 2 and c.key in compared:
                # an exact case's one batch: its comparison needs the spread of two a side
                p = replace(p, batches=2, seconds=2 * p.seconds, set_by="exact: two batches (a two-sample comparison)")
            return p
        for c in self.live:
            got = [pil.get((c.key, "pilot", i)) for i in range(prof.pilots(c.spec))]
            if any(b is None for b in got):
                continue
            self.pilots[c.key] = stack(got)
            self.plans[c.key] = plan(c)
        # two more timing batches at half the plan's spp, where that is far above the first's: the
        # pilot's calls and the first timing batch differ by a few thousand samples at 12 x 12 pixels,
        # too few to time a sample by, and the plan's batch count and predicted seconds read that cost
        # (docs/calibration.md); planned again with the faster, once
        again = [c for c in self.live if c.key in self.plans and c.spp is None
                 and c.spec.adapter.capabilities.cost == "measured" and (c.key, "timing", 0) in pil
                 and self.plans[c.key].batches > 1
                 and self.plans[c.key].spp >= RETIME_FACTOR * TIMING_FACTOR * prof.pilot_spp]
        if again:
            pil.update(self.runner.run([t for c in again for t in self._tasks(c, "timing", 3, self.plans[c.key].spp // 2,
                                                                              start=1)], "timing"))
            for c in again:
                self.plans[c.key] = plan(c)
        for a, b in self.ties:                  # the same plan for both: their batches pair up
            if a.key in self.plans and b.key in self.plans:
                pa, pb = self.plans[a.key], self.plans[b.key]
                for x, px, py in ((a, pa, pb), (b, pb, pa)):
                    self.plans[x.key] = replace(px, batches=max(pa.batches, pb.batches), spp=max(pa.spp, pb.spp),
                                                capped=pa.capped or pb.capped,
                                                set_by=px.set_by if (px.batches, px.spp) >= (py.batches, py.spp)
                                                else f"tied ({py.set_by} of the other side)")
        roomy = sorted({c.spec.display or c.spec.label for c in self.live
                        if c.key in self.plans and self.plans[c.key].room_seconds is not None})
        if self.budgeted and roomy:
            self.notes.append(f"--budget: {', '.join(roomy)} (images only, pixels not declared independent) planned "
                              "from the pilot's pixels guarded by its image means and fitted into the budget at the "
                              "seconds of the plan the image means' 90% upper bound would make: room for the precision "
                              "rounds that complete the planned batches, which the budget's clock would otherwise cut")
        for c in self.live:
            plan = self.plans.get(c.key)
            if plan is not None and plan.capped:
                self.notes.append(f"{c.name}: the plan that reaches the target exceeds the profile's {prof.max_spp} "
                                  f"spp per batch; {plan.batches} batches at the cap")

    def plan_summary(self) -> dict:
        """Each planned case's plan as JSON: batches x spp, what set the spp, the predicted seconds
        (a renderer whose cost is measured: its plan's; ours: one batch timed at the planned spp
        where ``--plan`` rendered it, else None), the information limit n* with the plan's
        samples over it (None where n* is zero or unknown), the most batches its precision
        rounds may render (:attr:`Plan.most_batches`), and for an undeclared images-only plan the
        lower quantile of its planned batches' spread they were sized for
        (:attr:`Plan.first_stage_quantile`), the batches its round is expected to take it to
        (:attr:`Plan.expected_batches`) and the seconds a budget fits for it
        (:attr:`Plan.room_seconds`; else None)."""
        out = {}
        for c in self.live:
            p = self.plans.get(c.key)
            if p is None:
                continue
            seconds = self.predicted_seconds(c)
            out[c.name] = {"batches": p.batches, "spp": p.spp, "set_by": p.set_by, "capped": p.capped,
                           "pixel_tests_would_need_spp": p.pixel_spp or None,
                           "replanned_batches": self.replanned.get(c.key), "most_batches": p.most_batches,
                           "room_seconds": self.predicted_seconds(c, room=True) if p.room_seconds is not None
                           else None, "first_stage_quantile": p.first_stage_quantile, "expected_batches": p.expected_batches,
                           "predicted_seconds": seconds, "timed_spp": self._timed_spp(c), "limit_spp": p.limit_spp,
                           "planned_over_limit": p.batches * p.spp / p.limit_spp if 0 < p.limit_spp < math.inf
                           else None}
        return out

    def _timed_spp(self, c) -> int | None:
        """The spp of the batch a case's predicted seconds were timed by: for a renderer whose cost is
        measured, its timing batch of most spp; for ours, the batch ``predicted_seconds`` reads."""
        if c.spec.adapter.capabilities.cost == "measured":
            return self.timed_spp.get(c.key)
        b = self.timings.get(c.key) or self.res.get((c.key, "main", 0))
        return None if b is None else int(b.spp)

    def predicted_seconds(self, c, overhead: float = 0.0, room: bool = False) -> float | None:
        """A planned case's predicted seconds of rendering in one process, main batches and
        convergence levels: a renderer whose cost is measured, from its pilot and timing batch (the
        plan's); ours, from one batch at the planned spp (``--plan``'s timing batch, or the first
        main batch where a budget probed it); None where neither was rendered. ``overhead``: the
        harness's own seconds per batch (:meth:`overhead_per_batch`), added per batch rendered.
        ``room``: a plan from the image means alone counts its bound plan's seconds instead
        (:attr:`Plan.room_seconds`: what a budget fits)."""
        p = self.plans[c.key]
        if c.spec.adapter.capabilities.cost == "measured":
            per_batch = (p.room_seconds if room and p.room_seconds is not None else p.seconds) / p.batches
        else:
            b = self.timings.get(c.key) or self.res.get((c.key, "main", 0))
            if b is None:
                return None
            per_batch = float(b.seconds)
        lv = registry.levels_of(c.checks)
        levels = sum(level_spp(p.spp, k) for k in lv) / p.spp
        return p.batches * (per_batch * (1.0 + levels) + overhead * (1 + len(lv)))

    def overhead_per_batch(self, batches: list, wall: float) -> float:
        """The harness's own seconds per batch beyond the render calls' (handing tasks to the
        processes, storing each batch, the checks' share), from a phase that rendered ``batches``
        in ``wall`` seconds over the runner's processes."""
        if not batches:
            return 0.0
        w = min(max(1, int(self.runner.workers)), len(batches))
        secs = [float(b.seconds) for b in batches]
        # (the phase's last wave leaves processes idle: up to one batch each, not the harness's cost)
        busy = wall * w - (w - 1) * float(np.median(secs))
        return max(0.0, busy - sum(secs)) / len(batches)

    def probe_main(self) -> float:
        """For a budget: the first main batch of each planned case, timed (ours: what its plan
        counts in samples, in seconds); the main batches then start after it, so nothing is
        rendered twice. Returns the harness's own seconds per batch measured on them."""
        probe = [t for c in self.live if c.key in self.plans for t in self._tasks(c, "main", 1, self.plans[c.key].spp)]
        t1 = time.perf_counter()
        got = self.runner.run(probe, "timing (budget)") if probe else {}
        wall = time.perf_counter() - t1
        for (key, _, _), b in got.items():
            self.res[(key, "main", 0)] = b
            self.batches[key] = 1
        return self.overhead_per_batch(list(got.values()), wall)

    def fit_budget(self, budget: float, spent: float, overhead: float, saved: Path | None = None) -> None:
        """Which planned cases ``budget`` wall seconds can verify at the target, with ``spent``
        seconds gone (the references, the pilots, the probe) and ``overhead`` harness seconds per
        batch (:func:`~harness.suite.plan.fit_budget`: cases judged together kept or left out
        together, cheapest first, over the runner's processes; a plan from the image means alone
        at its bound plan's seconds, :attr:`Plan.room_seconds`). The rest become SKIP rows saying
        what they would need; no case gets fewer samples than its plan. The choice is written to
        ``saved`` and read back from it by a resumed run (whose reused batches take no time), so
        the resumed run verifies the same cases (:class:`budget.BudgetRecord`, which also replays
        a precision round the clock cut). ``self.budget``: the choice as JSON
        (reports.verdict.budget_lines prints it)."""
        planned = [c for c in self.live if c.key in self.plans]
        workers = max(1, int(self.runner.workers))
        self.budget_record = BudgetRecord(saved, budget)
        before = self.budget_record.data
        if before is not None:
            spent, overhead = before["spent"], before["overhead"]
        secs = {c.key: (0.0 if self.runner.errors.get(c.key) else self.predicted_seconds(c, overhead, room=True))
                for c in planned}
        if before is not None:
            kept = set(before["kept"]) & set(secs)
        else:
            linked = [(p.lo.key, p.hi.key) for p in self.pairs] + [(a.key, b.key) for a, b in self.comparisons] + \
                [(a.key, b.key) for a, b in self.ties]
            kept = fit_budget(secs, budget_groups([c.key for c in planned], linked),
                              (1.0 - BUDGET_RESERVE) * (budget - spent), workers)
            self.budget_record.choose(budget, spent, overhead, kept)
        out = [c for c in planned if c.key not in kept]
        left_out = {}
        for c in out:
            p, sec = self.plans.pop(c.key), secs[c.key]
            need = "an unknown time" if sec is None else f"~{sec / workers:.3g} s on {workers} process(es)"
            room = " with room for its precision rounds" if p.room_seconds is not None else ""
            self.skips[c.key] = (f"--budget {budget:g} s: left out, not verified: its plan ({p.batches} x {p.spp} spp, "
                                 f"set by {p.set_by}) would need {need}{room}")
            left_out[c.name] = {"batches": p.batches, "spp": p.spp, "set_by": p.set_by,
                                "predicted_seconds": None if sec is None else sec / workers}
        dropped = {c.key for c in out}
        self.live = [c for c in self.live if c.key not in dropped]
        used = sum(secs[k] or 0.0 for k in kept) / workers
        self.budget = {"seconds": budget, "workers": workers, "spent_seconds": spent,
                       "overhead_per_batch": overhead, "predicted_seconds": used,
                       "verified": [c.name for c in planned if c.key in kept], "left_out": left_out}

    def _over_budget(self, want: dict) -> bool:
        """Whether rendering ``want`` (case key -> batches) would take the run past its budget's
        wall clock (the batches' own seconds, over the processes). The wall clock: a precision
        round is cut only where the budget has really run out; a run that finished within its
        budget and its resumption render the same rounds."""
        b = self.budget
        w, c = b["workers"], b["overhead_per_batch"]
        more = sum((n - self.batches[k]) * (c + float(np.mean([self.res[(k, "main", i)].seconds
                                                                for i in range(self.batches[k])])))
                   for k, n in want.items()) / w
        return time.perf_counter() + more > self.deadline

    # ---------------------------------------------------------------- the main batches and their looks
    def main_batches(self) -> list:
        """The main batches in stages, with interim looks (sequential stopping: O'Brien-Fleming
        spending of the run's alpha over its stages), the precision rounds after the last stage,
        then the decision."""
        settings = self.settings
        spend = obf_spending(settings.alpha)
        stages = {c.key: look_batches(self.plans[c.key].batches) for c in self.live if c.key in self.plans}
        self.running = set(stages)
        final, saved = {}, 0
        for k, a_k in enumerate(spend):
            last = k == len(spend) - 1
            tasks = []
            for c in self.live:
                if c.key not in self.running:
                    continue
                st_k = stages[c.key]
                lo = self.batches.get(c.key, 0)
                hi = st_k[min(k, len(st_k) - 1)] if not last else st_k[-1]
                B, spp = self.plans[c.key].batches, self.plans[c.key].spp
                tasks += self._tasks(c, "main", max(B, hi), spp)[lo:hi]
                self.batches[c.key] = hi
                if last:
                    for lv in registry.levels_of(c.checks):
                        tasks += self._tasks(c, level_purpose(lv), B, level_spp(spp, lv))
            if self.interleave:
                tasks = self._interleaved(tasks)
            self.res.update(self.runner.run(tasks, "batches" if last else f"batches (look {k + 1})"))
            if last:
                self.precision_rounds(a_k / self.m)
            look = [c for c in self.cases if c.key in self.running or (last and c.key not in final)]
            rows_k = []
            for c in look:
                rows_k += self.case_rows(c, self.notes if last else [])
            if last:
                rows_k += self._pair_and_comparison_rows()
            rows_k = decide(rows_k, settings, alpha=a_k, m=self.m)
            if last:
                final["rest"] = rows_k
                break
            for key in list(self.running):
                rs = [r for r in rows_k if r.key == key]
                if _stops(rs, settings):
                    self.running.discard(key)
                    final[key] = rs
                    saved += self.replanned.get(key, self.plans[key].batches) - self.batches[key]
            if k == 0:
                self.replan(stages, spend[-1] / self.m)
        rows = [r for key, rs in final.items() if key != "rest" for r in rs] + final["rest"]
        order = {c.name: i for i, c in enumerate(self.cases)}
        rows.sort(key=lambda r: order.get(r.case, len(order)))
        if self.replanned:
            fewer = sum(max(0, self.plans[k].batches - n) for k, n in self.replanned.items())
            more = sum(max(0, n - self.plans[k].batches) for k, n in self.replanned.items())
            self.notes.append(f"the first look re-planned {len(self.replanned)} cases' batch counts from their first "
                              f"batches (their moments, or each pixel's spread): {fewer} planned batches not needed, "
                              f"{more} added")
        if saved:
            stopped = [k for k in final if k != "rest"]
            self.notes.append(f"sequential looks stopped {len(stopped)} cases early: {saved} planned batches not "
                              "rendered")
        return rows

    def _pair_and_comparison_rows(self) -> list:
        settings, stacks = self.settings, self.stacks
        rows = [pair_row(p, stacks, self.skips, self.refs, settings.alpha) for p in self.pairs]
        for a_case, b_case in self.comparisons:
            st = stacks.get(a_case.key)
            rows += [replace(r, spp=st.spp if st else None, batches=st.n if st else None)
                     for r in comparison_rows(a_case, b_case, stacks, self.skips, self.refs, settings, self.pilots,
                                              self.first_stage)]
        return rows

    def replan(self, stages: dict, a: float) -> None:
        """After the first look: each running case's batch count planned again from its main batches
        so far (:func:`plan.look_variance`, at the same spp, for Holm's strictest threshold ``a``),
        between the batches it has and its plan's most (:attr:`Plan.most_batches`: EXTEND_MAX x),
        at least the profile's fewest and what the per-pixel tests' skew floor needs at the case's
        spp; its
        plan stays where even that many would not reach the target (see :meth:`precision_rounds`).
        Under a budget, never more than its plan (growing is the precision rounds' part, and they
        check the budget). Only where pixels are independent (``RendererSpec.independent_pixels``:
        a filter that correlates them makes the sum of their spreads too small). Not with a
        tolerance or a consistency ladder (their plans keep a margin and no rounds follow), nor for
        a convergence check (its levels pair with the main batches, one each), nor at a fixed spp,
        nor for a tied pair or a two-sample comparison (their sides keep the plan that pairs them)."""
        settings = self.settings
        if settings.tolerance > 0:
            return
        linked = {x.key for ab in list(self.ties) + list(self.comparisons) for x in ab}
        for c in self.live:
            key = c.key
            p = self.plans.get(key)
            if key not in self.running or key in linked or c.spp is not None or p is None or p.batches < 2 \
                    or not c.spec.independent_pixels or registry.sample_checks_only(c) \
                    or self.runner.errors.get(key) \
                    or registry.levels_of(c.checks) \
                    or any(registry.get(n).bias_unit == "relative-limit" for n in c.checks):
                continue
            have = self.batches[key]
            got = [self.res.get((key, "main", i)) for i in range(have)]
            if have < 2 or any(b is None for b in got):
                continue
            st = stack(got)
            var, moments = look_variance(st, self.refs[key][1])
            tgt = (c.target or settings.target_bias) / registry.target_scale(c.checks)
            most = p.batches if self.budget is not None else p.most_batches
            least = min(self.prof.choices(c.spec))
            pil = self.pilots.get(key)
            if pil is not None and pil.skewness and not p.pixel_spp and \
                    any(registry.get(n).skew_floor for n in c.checks):
                # the per-pixel tests' skew floor is in samples per pixel: fewer batches than it needs
                # would leave their pixel means too skewed, and those tests skipped
                least = max(least, math.ceil((pil.skewness / checks.MAX_MEAN_SKEW) ** 2 / p.spp))
            n = replan_batches(var, p.spp, have, least, most, a, tgt, pixel_dof(st, self.refs[key][1]), moments)
            if n is None or n == p.batches:
                continue
            self.replanned[key] = n
            stages[key] = [max(have, x) for x in look_batches(n)]

    # ---------------------------------------------------------------- precision
    def precision_rounds(self, a: float) -> None:
        """After a case's planned batches: if the spread of its batch means is wider than its plan
        expected, so that a bias test could not see the target at threshold ``a``, more main
        batches at its spp, in rounds, up to its plan's most (:attr:`Plan.most_batches`: EXTEND_MAX x
        its batches, or for a plan from the image means alone the bound plan's EXTEND_MAX x; the
        rule reads the spread and the shape of the batch means, never their mean). An image-mean
        test on the image means alone then divides by the spread of the batches before the rounds
        (``first_stage``), on their dof, and its round is sized from it once (Stein's two-stage
        test, :func:`batches_needed`): exact for normal batch means, where the spread of all the
        batches made it 1.13x nominal at Holm's thresholds (docs/calibration.md). A spread pooled
        over independent pixels, whose hundreds of dof hardly move, is read after each round as
        before. A
        case that could not see the target even at that many still gets them: the
        batches narrow an inconclusive verdict, and they calibrate it (giving them up, a correct
        renderer whose batch means are skewed, one lognormal factor per render, FAILed in 2 of 20
        runs at its plan's 64 batches, where at 256 it is INCONCLUSIVE in all 20). Not for a row
        whose batch means are far from normal: more batches of fireflies widen their range, and
        a planted clamp's -72% bias, FAILed by the shape-free rule at its planned batches, was
        INCONCLUSIVE at 90 (tests/harness/suite/test_shape_free.py). A two-sample
        comparison extends both its sides alike, sized from both sides' spreads before the rounds,
        which its test then divides by (:func:`verdict.comparison_rows`). Not with a tolerance
        (its promise reads the bias), nor at a fixed spp."""
        settings = self.settings
        if settings.tolerance > 0:
            return
        target = settings.target_bias

        def need(rows, B, most, tgt):
            return max([B] + [batches_needed(r, B, a, tgt, most) for r in rows])
        for c in self.live:
            if c.key in self.running and c.spp is None and c.key in self.batches:
                self.first_stage[c.key] = self.batches[c.key]
        added = {}
        for k_round in range(PRECISION_ROUNDS):
            open_ = {c.key: c for c in self.live if c.key in self.running and c.spp is None
                     and not self.runner.errors.get(c.key)}
            want = {}
            for c in open_.values():
                B = self.batches[c.key]
                n = need(self.case_rows(c, []), B, self.plans[c.key].most_batches,
                         (c.target or target) / registry.target_scale(c.checks))
                if n > B:
                    want[c.key] = n
            for x, y in self.comparisons:
                if x.key in open_ and y.key in open_ and x.key in self.stacks and y.key in self.stacks:
                    # the difference's se^2 = s_x^2 / B_x + s_y^2 / B_y, each s from the side's batches
                    # before the rounds (first_stage: the Behrens-Fisher row, whose quantiles stay put as
                    # both sides grow): both sides' batches grow by one factor f, found on the pooled count
                    Bv = self.batches[x.key] + self.batches[y.key]
                    n = need(comparison_rows(x, y, self.stacks, self.skips, self.refs, settings, self.pilots,
                                             self.first_stage), Bv,
                             int(math.ceil(max(self.plans[x.key].extend, self.plans[y.key].extend) * Bv)), target)
                    f = n / Bv
                    for c in (x, y):
                        n_c = min(int(math.ceil(self.batches[c.key] * f)), self.plans[c.key].most_batches)
                        if n_c > self.batches[c.key]:
                            want[c.key] = max(want.get(c.key, 0), n_c)
            for x, y in self.ties:              # tied cases keep one batch count (their batches pair up)
                if x.key in want or y.key in want:
                    n = max(want.get(x.key, self.batches.get(x.key, 0)), want.get(y.key, self.batches.get(y.key, 0)))
                    for c in (x, y):
                        if c.key in open_ and n > self.batches[c.key]:
                            want[c.key] = n
            if not want:
                break
            if self.budget is not None and self.budget_record.cut(k_round, lambda: self._over_budget(want)):
                self.notes.append("--budget: the next precision round would exceed the budget, so it was not rendered; "
                                  "a bias test whose spread stayed wider than planned says INCONCLUSIVE")
                break
            tasks = [t for key, n in want.items()
                     for t in self._tasks(open_[key], "main", n, self.plans[key].spp, start=self.batches[key])]
            self.res.update(self.runner.run(self._interleaved(tasks) if self.interleave else tasks,
                                            "batches (precision)"))
            for key, n in want.items():
                added[key] = added.get(key, 0) + n - self.batches[key]
                self.batches[key] = n
        if self.budget is not None:
            self.budget_record.rounds_done()
        if added:
            self.notes.append(f"{len(added)} cases' final spread was wider than planned: {sum(added.values())} "
                              "batches added until their bias tests could see the target")

    def spread_stage(self, c, rows) -> int | None:
        """The batches before the precision rounds where the rounds sized this case's batch count
        from its image means' own spread (its image-mean test not pooled over pixels: Stein's
        design), else None. A comparison of two runs (``furnace compare``) reads that side's
        spread from them (:func:`harness.compare.case_stats`)."""
        b0 = self.first_stage.get(c.key)
        if b0 is None:
            return None
        mean = [r for r in rows if r.key == c.key and r.check.name == "image-mean" and r.status != "SKIP"]
        return b0 if mean and _on_image_means(mean[0].check) and mean[0].check.se else None

    # ---------------------------------------------------------------- timing pairs
    def time_pairs(self, alpha_thr: float, tol: float) -> None:
        """Interleaved batch pairs of the tied cases at their spp, timed only (their images are not
        judged), in rounds until every tie's paired time ratio keeps its promise at ``alpha_thr``
        or has TIME_PAIRS_MAX x its main pairs. Each round reads the spread of all pairs so far
        (precision only: the rule never looks at the ratio itself)."""
        def timed(c):
            st, ref = self.stacks[c.key], self.refs[c.key][1]
            return {"seconds": [float(s) for s in st.seconds] + self.time_seconds.get(c.key, []),
                    "spp": st.spp, "pixels": ref.mask.size}
        ties = [(a, b) for a, b in self.ties if a.key in self.stacks and b.key in self.stacks and a.key in self.refs
                and b.key in self.refs and (self.stacks[a.key].n, self.stacks[a.key].spp)
                == (self.stacks[b.key].n, self.stacks[b.key].spp)]    # (pairs after the main ones line up)
        added = {}
        for _ in range(TIME_ROUNDS):
            tasks = []
            for a, b in ties:
                main = min(self.stacks[a.key].n, self.stacks[b.key].n)
                done = len(self.time_seconds.get(a.key, []))
                need = time_pairs_needed(timed(a), timed(b), alpha_thr, tol)
                if need is None or need <= main + done or main + done >= TIME_PAIRS_MAX * main:
                    continue
                upto = min(need, TIME_PAIRS_MAX * main) - main
                for c in (a, b):
                    tasks += self._tasks(c, "time", upto, self.stacks[c.key].spp, start=done)
                added[a.key] = upto
            if not tasks:
                break
            got = self.runner.run(self._interleaved(tasks), "timing pairs")
            if any((t.case_id, "time", t.idx) not in got for t in tasks):   # a batch failed: keep what is whole
                self.notes.append("timing pairs: a batch failed; the time ratio uses the pairs before it")
                break
            for t in sorted(tasks, key=lambda t: t.idx):
                self.time_seconds.setdefault(t.case_id, []).append(float(got[(t.case_id, "time", t.idx)].seconds))
        if added:
            self.notes.append(f"timing pairs: {sum(added.values())} more interleaved batch pairs over {len(added)} "
                              f"comparisons, so that a time ratio of {1 + TIME_PROMISE * tol:g} is worse with 99% power")
        for a, b in ties:
            need = time_pairs_needed(timed(a), timed(b), alpha_thr, tol)
            have = self.stacks[a.key].n + len(self.time_seconds.get(a.key, []))
            if need is not None and need > have:
                self.notes.append(f"{a.name} / {b.spec.display or b.spec.label}: the time ratio's spread would need "
                                  f"{need} batch pairs for the promise, {have} rendered (at most {TIME_PAIRS_MAX}x the "
                                  "main pairs): its time verdict may be inconclusive")

    # ---------------------------------------------------------------- a case's rows
    def case_rows(self, c, notes: list) -> list:
        """The rows of one case from its main batches (the first ``self.batches[c.key]`` of them)."""
        alpha = self.settings.alpha
        if self.skips[c.key]:
            return [replace(skip_row(c.name, chk, self.skips[c.key], alpha), key=c.key) for chk in c.checks]
        err = self.runner.errors.get(c.key)
        got = [self.res.get((c.key, "main", i)) for i in range(self.batches[c.key])] if c.key in self.batches else [None]
        if err or any(b is None for b in got):
            return [Row(c.name, CheckResult("render", math.nan, 0.0, alpha, False,
                                            f"renderer failed: {err or 'missing batches'}"), status="FAIL", key=c.key)]
        st = self.stacks[c.key] = stack(got)
        e, ref = self.refs[c.key]
        truncated = sum(b.meta.get("truncated_paths", 0) for b in got)
        if truncated:
            notes.append(f"{c.name}: {truncated} paths reached the hard depth cap (reported as bias)")
        d = CaseData(c, st, e, ref, self.scenes[c.key], self.pilots.get(c.key), self.res,
                     self.first_stage.get(c.key))
        return [replace(r, spp=st.spp, batches=st.n, key=c.key) for r in case_rows(d, self.settings)]


def _on_image_means(check) -> bool:
    """An image-mean test on the image means alone (not pooled over independent pixels): its
    round and, after it, its spread read the batches before the rounds (Stein's design)."""
    return check.name == "image-mean" and not check.assumes_independent_pixels


def batches_needed(r, B: int, a: float, target: float, most: int) -> int:
    """The main batches a row's bias test needs, at least B, for a detectable bias within
    ``target`` at threshold ``a`` (``most`` where even that many would not do), from its spread
    alone (never its mean); B for a row that promises no bias, or whose batch means are far
    from normal (they need their own batch count: the row says it). A spread pooled over
    independent pixels has (B - 1) x its per-batch dof. The image-mean test on the image means
    alone keeps the spread and dof of the batches before the rounds (Stein's two-stage test:
    :func:`checks.global_mean_test`'s ``spread_batches``), so its need is read once, from them,
    on their dof; a row that already says so asks for nothing more."""
    if not (r.promises_bias and r.check.se is not None) or \
            r.check.extra.get("normality", {}).get("p", 1.0) <= checks.NORMALITY_ALPHA:
        return B
    sd = float(r.check.se) * math.sqrt(B)
    bf = r.check.extra.get("behrens_fisher")
    if bf is not None:                      # (a comparison on its sides' first spreads: fixed quantiles)
        got = batches_to_reach(sd, B, a, target, most, quantiles=bf_quantiles(a / 2, 1 - POWER, bf))
    elif _on_image_means(r.check):
        got = batches_to_reach(sd, B, a, target, most, dof=float(r.check.dof))
    else:
        per_batch = float(r.check.dof) / (B - 1) if r.check.assumes_independent_pixels and r.check.dof \
            and B > 1 else 1.0
        got = batches_to_reach(sd, B, a, target, most, per_batch)
    return max(B, most if got is None else got)


def _stops(rows, settings) -> bool:
    """Whether an interim look ends a case: one of its rows failed; or, with a tolerance, every
    statistical row passed and every bias test showed its bias within the tolerance. Not while a
    row's rejection is withheld because its batch means are far from normal: stopped there, it
    would be judged INCONCLUSIVE at that look's sliver of alpha with a handful of batches, where
    the shape-free rule cannot fire (12 batches: sign test p >= 4.9e-4), however large its bias
    (a clamped LuxCore's -89%, p = 2.3e-32, tests/harness/renderers/test_luxcore.py); the case
    goes on to its next look, where more batches can decide it."""
    if any(r.withheld for r in rows):
        return False
    if any(r.status == "FAIL" for r in rows):
        return True
    stat = [r for r in rows if r.status != "SKIP" and r.check.alpha > 0]
    return settings.tolerance > 0 and bool(stat) and all(r.status == "PASS" for r in stat) \
        and any(r.promises_bias for r in stat)
