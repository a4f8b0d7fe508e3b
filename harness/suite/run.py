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
from ..compare import case_stats
from ..runner import Observer, Runner, Task, batch_seeds
from ..stats.result import CheckResult
from ..store import RunStore
from .applicability import reference_for, skip_reason
from .cases import PROFILES
from .images import write_case_images
from . import registry
from .plan import (EXTEND_MAX, FIRST_LOOK_SHARE, TIMING_FACTOR, expected_rows, extension_reaches,
                   level_purpose, level_spp, look_batches, obf_spending, plan_case)
from .settings import Settings
from .verdict import CaseData, Row, Verdict, case_rows, comparison_rows, decide, pair_row, skip_row, write_diagnostics

__all__ = ["run_suite"]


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
              executor=None, ties=(), interleave: bool = False) -> Verdict:
    """Pilot, plan, the main batches with their interim looks, the first look's decision, a second
    look where the budget allows, then images and notes. ``executor``: where batches render
    (default: the local process pool of ``workers``). ``ties``: pairs of cases that render the same
    plan (the larger of their two) so that their batches pair up; ``interleave``: each stage's
    tasks ordered by batch index across cases (batch i of every case, then i + 1: what
    ``furnace compare --render`` times as pairs)."""
    t0 = time.perf_counter()
    run = _Run(settings, Runner(store, run_id, workers=workers, observer=observer, executor=executor),
               _merge(cases, pairs, comparisons), list(pairs), list(comparisons), ties=list(ties),
               interleave=interleave)
    run.pilot_and_plan()
    rows = run.first_look()
    rows = run.second_look(rows)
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
    stats = {c.name: {**case_stats(c, run.stacks[c.key], run.refs[c.key][1]), "status": worst.get(c.name, "PASS")}
             for c in run.cases if c.key in run.stacks and c.key in run.refs}
    return Verdict(rows, settings.alpha, settings.target_bias, run_id, time.perf_counter() - t0, run.notes, images, data,
                   stats, run.plan_summary())


def plan_suite(cases, pairs=(), comparisons=(), *, settings: Settings, store: RunStore, run_id: str,
               workers: int | None = None, observer: Observer | None = None, executor=None) -> dict:
    """The plan of a run without its main batches: each case's pilot (and timing batch) rendered,
    then ``{"plans": case name -> plan (run.plan_summary), "skips": case name -> reason,
    "threshold": Holm's strictest alpha the plan aims at, "notes": [...]}``."""
    run = _Run(settings, Runner(store, run_id, workers=workers, observer=observer, executor=executor),
               _merge(cases, pairs, comparisons), list(pairs), list(comparisons))
    run.pilot_and_plan()
    # a renderer whose plan counts samples (ours) has no timing batch: one batch at each case's
    # planned spp times it (a pilot's few samples are mostly the call's overhead)
    probe = [t for c in run.live if c.key in run.plans and c.spec.adapter.capabilities.cost != "measured"
             for t in run._tasks(c, "timing", 1, run.plans[c.key].spp)]
    got = run.runner.run(probe, "timing") if probe else {}
    run.timings = {c.key: got.get((c.key, "timing", 0)) for c in run.live}
    return {"plans": run.plan_summary(), "skips": {c.name: run.skips[c.key] for c in run.cases if run.skips[c.key]},
            "threshold": settings.alpha * FIRST_LOOK_SHARE / run.m, "notes": run.notes}


class _Run:
    """One suite run as it goes, keyed by case key: the merged cases, their scenes, skip reasons,
    (entry, reference), pilot stacks and plans; the main batches counted so far, every rendered
    batch, and the stacks the checks used; the notes for the verdict."""

    def __init__(self, settings: Settings, runner: Runner, cases: list, pairs: list, comparisons: list, *,
                 ties=(), interleave: bool = False):
        self.settings, self.runner, self.cases, self.pairs, self.comparisons = settings, runner, cases, pairs, comparisons
        self.ties, self.interleave = list(ties), interleave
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

    def _tasks(self, c, purpose: str, n: int, spp: int, start: int = 0) -> list:
        seeds = batch_seeds(self.settings.seed, c.key, purpose, n)
        return [Task(c.key, purpose, i, c.spec, self.scenes[c.key], spp, seeds[i]) for i in range(start, n)]

    # ---------------------------------------------------------------- pilot and plan
    def pilot_and_plan(self) -> None:
        """Each live case's pilot, and for a renderer whose cost is measured one timing batch at a
        larger spp (its render call's overhead); then its plan, aimed at Holm's strictest threshold
        at the first look."""
        prof, settings = self.prof, self.settings
        tasks = []
        for c in self.live:
            tasks += self._tasks(c, "pilot", prof.pilots(c.spec), prof.pilot_spp)
            if c.spec.adapter.capabilities.cost == "measured":   # (a plan that counts samples needs none: plan.py)
                tasks += self._tasks(c, "timing", 1, TIMING_FACTOR * prof.pilot_spp)
        pil = self.runner.run(tasks, "pilot")
        alpha_thr = settings.alpha * FIRST_LOOK_SHARE / self.m
        two_sample_only = {x.key for ab in self.comparisons for x in ab if not A.get(x.scene).closed_form}
        for c in self.live:
            got = [pil.get((c.key, "pilot", i)) for i in range(prof.pilots(c.spec))]
            if any(b is None for b in got):
                continue
            self.pilots[c.key] = stack(got)
            target = c.target or settings.tolerance or settings.target_bias
            if c.key in two_sample_only:     # a scene without closed form: its Welch test carries both sides'
                target /= math.sqrt(2.0)     # variances; each side plans for half of the squared target
            plan = plan_case(c, self.pilots[c.key], pil.get((c.key, "timing", 0)), self.refs[c.key][1], prof,
                             alpha_thr, target)
            if c.spp is not None:            # a fixed spp (furnace diagnose's sample-count axis)
                plan = replace(plan, spp=c.spp, capped=False, set_by="fixed spp")
            self.plans[c.key] = plan
        for a, b in self.ties:                  # the same plan for both: their batches pair up
            if a.key in self.plans and b.key in self.plans:
                pa, pb = self.plans[a.key], self.plans[b.key]
                for x, px, py in ((a, pa, pb), (b, pb, pa)):
                    self.plans[x.key] = replace(px, batches=max(pa.batches, pb.batches), spp=max(pa.spp, pb.spp),
                                                capped=pa.capped or pb.capped,
                                                set_by=px.set_by if (px.batches, px.spp) >= (py.batches, py.spp)
                                                else f"tied ({py.set_by} of the other side)")
        for c in self.live:
            plan = self.plans.get(c.key)
            if plan is not None and plan.capped:
                self.notes.append(f"{c.name}: the plan that reaches the target exceeds the profile's {prof.max_spp} "
                                  f"spp per batch; {plan.batches} batches at the cap")

    def plan_summary(self) -> dict:
        """Each planned case's plan as JSON: batches x spp, what set the spp, the predicted seconds
        (a renderer whose cost is measured: its plan's; ours: one batch timed at the planned spp
        where ``--plan`` rendered it, else None), and the information limit n* with the plan's
        samples over it (None where n* is zero or unknown)."""
        out = {}
        for c in self.live:
            p = self.plans.get(c.key)
            if p is None:
                continue
            if c.spec.adapter.capabilities.cost == "measured":
                seconds = p.seconds
            else:                               # (one batch at the planned spp, where --plan rendered it)
                timing = self.timings.get(c.key)
                seconds = None if timing is None else p.batches * float(timing.seconds)
            out[c.name] = {"batches": p.batches, "spp": p.spp, "set_by": p.set_by, "capped": p.capped,
                           "predicted_seconds": seconds, "limit_spp": p.limit_spp,
                           "planned_over_limit": p.batches * p.spp / p.limit_spp if 0 < p.limit_spp < math.inf
                           else None}
        return out

    # ---------------------------------------------------------------- the first look
    def first_look(self) -> list:
        """The main batches in stages, with interim looks (sequential stopping: O'Brien-Fleming
        spending of the first look's alpha over its stages), then the first look's decision."""
        settings = self.settings
        spend = obf_spending(settings.alpha * FIRST_LOOK_SHARE)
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
                tasks += self._tasks(c, "main", B, spp)[lo:hi]
                self.batches[c.key] = hi
                if last:
                    for lv in registry.levels_of(c.checks):
                        tasks += self._tasks(c, level_purpose(lv), B, level_spp(spp, lv))
            if self.interleave:
                tasks.sort(key=lambda t: t.idx)     # (stable: the cases' order within an index)
            self.res.update(self.runner.run(tasks, "batches" if last else f"batches (look {k + 1})"))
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
                    saved += self.plans[key].batches - self.batches[key]
        rows = [r for key, rs in final.items() if key != "rest" for r in rs] + final["rest"]
        order = {c.name: i for i, c in enumerate(self.cases)}
        rows.sort(key=lambda r: order.get(r.case, len(order)))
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
                     for r in comparison_rows(a_case, b_case, stacks, self.skips, self.refs, settings)]
        return rows

    # ---------------------------------------------------------------- the second look
    def second_look(self, rows: list) -> list:
        """More batches for the cases that could not see the target bias, if the budget allows; the
        look is paid for in alpha (Bonferroni over the two looks: FWER <= alpha)."""
        settings = self.settings
        look1 = settings.alpha * FIRST_LOOK_SHARE
        extend = _extensions(rows, self.cases, self.batches, settings, self.prof, (settings.alpha - look1) / max(self.m, 1))
        extend = {k: v for k, v in extend.items() if k in self.running}
        if not extend:
            return rows
        tasks = [t for c in self.cases if c.key in extend
                 for t in self._tasks(c, "main", extend[c.key], self.plans[c.key].spp, start=self.batches[c.key])]
        self.res.update(self.runner.run(tasks, "second look"))
        new_rows = []
        for c in self.cases:
            if c.key in extend:
                self.batches[c.key] = extend[c.key]
                new_rows += self.case_rows(c, [])
        new_rows = decide(new_rows, settings, alpha=settings.alpha - look1, m=self.m)
        self.notes.append(f"second look (alpha {settings.alpha - look1:g}) for {len(extend)} cases: {len(tasks)} "
                          "batches added")
        return [r for r in rows if r.key not in set(extend)] + new_rows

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
        d = CaseData(c, st, e, ref, self.scenes[c.key], self.pilots.get(c.key), self.res)
        return [replace(r, spp=st.spp, batches=st.n, key=c.key) for r in case_rows(d, self.settings)]


def _stops(rows, settings) -> bool:
    """Whether an interim look ends a case: one of its rows failed; or, with a tolerance, every
    statistical row passed and every bias test showed its bias within the tolerance."""
    if any(r.status == "FAIL" for r in rows):
        return True
    stat = [r for r in rows if r.status != "SKIP" and r.check.alpha > 0]
    return settings.tolerance > 0 and bool(stat) and all(r.status == "PASS" for r in stat) \
        and any(r.promises_bias for r in stat)


def _extensions(rows, cases, batches, settings, prof, a2: float) -> dict:
    """Cases to render more batches for at the second look, and their new batch counts: a case
    none of whose rows failed, with a bias row that was INCONCLUSIVE for want of samples (not for
    non-normal batch means: those need their own, larger number of batches, which they report),
    gets the fewest batches (at its spp, up to EXTEND_MAX times its first look's) with which its
    current spread would reach the target at the second look's threshold ``a2`` (the same margin
    for the final spread as the plan)."""
    by_case: dict = {}
    for r in rows:
        by_case.setdefault(r.key, []).append(r)
    target = settings.tolerance or settings.target_bias
    out = {}
    for c in cases:
        rs = by_case.get(c.key, [])
        if not rs or any(r.status == "FAIL" for r in rs) or c.key not in batches:
            continue
        inc = [r for r in rs if r.status == "INCONCLUSIVE" and r.promises_bias and r.needs_spp is not None]
        if not inc:
            continue
        r = inc[0]
        B1 = batches[c.key]
        sd = float(r.check.se) * math.sqrt(B1)
        for B in range(B1 + 1, EXTEND_MAX * B1 + 1):
            if extension_reaches(sd, B, a2, target):
                out[c.key] = B
                break
    return out

