"""``run_suite``: pilot, plan, batches, checks, one decision.

Renders each case's pilot, plans its batches (:mod:`.plan`), renders them
(stored at once, resumable), runs the checks (:mod:`.verdict`) and applies
Holm-Bonferroni over every statistical p-value of the run.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from dataclasses import dataclass, field, replace

import analytic_scenes as A

from ..batch import stack
from ..runner import Observer, Runner, Task, batch_seeds
from ..stats.result import CheckResult
from ..store import RunStore
from .applicability import reference_for, skip_reason
from .cases import PROFILES
from .images import write_case_images
from .plan import (EXTEND_MAX, FIRST_LOOK_SHARE, LEVELS, TIMING_FACTOR, expected_rows, extension_reaches,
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
              executor=None) -> Verdict:
    """``executor``: where batches render (default: the local process pool of ``workers``)."""
    t0 = time.perf_counter()
    prof = PROFILES[settings.profile]
    alpha, seed = settings.alpha, settings.seed
    runner = Runner(store, run_id, workers=workers, observer=observer, executor=executor)
    all_cases = _merge(cases, pairs, comparisons)
    scenes = {c.key: A.get(c.scene).scene(c.size, c.size) for c in all_cases}
    refs, skips = {}, {}
    for c in all_cases:
        skips[c.key] = c.skip or skip_reason(c, scenes[c.key])
        if not skips[c.key]:
            e = A.get(c.scene)
            refs[c.key] = e, reference_for(e, scenes[c.key], c.spec.config(), c.spec.pixel_filter, c.depth)
    live = [c for c in all_cases if not skips[c.key]]
    two_sample_only = {x.key for ab in comparisons for x in ab if not getattr(A.get(x.scene), "closed_form", True)}
    # ---- pilot, and for another renderer one timing batch at a larger spp (its render call's overhead)
    tasks = []
    for c in live:
        n_pilot = prof.pilots(c.spec)
        tasks += [Task(c.key, "pilot", i, c.spec, scenes[c.key], prof.pilot_spp, sd)
                  for i, sd in enumerate(batch_seeds(seed, c.key, "pilot", n_pilot))]
        if c.spec.kind != "reference":             # (our tracer plans from samples: see plan.py)
            tasks.append(Task(c.key, "timing", 0, c.spec, scenes[c.key], TIMING_FACTOR * prof.pilot_spp,
                              batch_seeds(seed, c.key, "timing", 1)[0]))
    pil = runner.run(tasks, "pilot")
    pilots, plans, notes = {}, {}, []
    # Holm's strictest threshold at the first look (the plan aims at it)
    alpha_thr = alpha * FIRST_LOOK_SHARE / expected_rows(live, pairs, comparisons)
    for c in live:
        got = [pil.get((c.key, "pilot", i)) for i in range(prof.pilots(c.spec))]
        if any(b is None for b in got):
            continue
        pilots[c.key] = stack(got)
        target = settings.tolerance or settings.target_bias
        if c.key in two_sample_only:     # a scene without closed form: its Welch test carries both sides'
            target /= math.sqrt(2.0)     # variances; each side plans for half of the squared target
        plans[c.key] = plan_case(c, pilots[c.key], pil.get((c.key, "timing", 0)), refs[c.key][1], prof,
                                 alpha_thr, target)
        if c.spp is not None:            # a fixed spp (furnace diagnose's sample-count axis)
            plans[c.key] = replace(plans[c.key], spp=c.spp, capped=False)
        if plans[c.key].capped:
            notes.append(f"{c.name}: the plan that reaches the target exceeds the profile's {prof.max_spp} spp "
                         f"per batch; {plans[c.key].batches} batches at the cap")
    # ---- main batches in stages, with interim looks (sequential stopping), then the first look's
    # final decision; O'Brien-Fleming spending of the first look's alpha over its stages
    look1 = alpha * FIRST_LOOK_SHARE
    m = expected_rows(live, pairs, comparisons)
    spend = obf_spending(look1)
    stages = {c.key: look_batches(plans[c.key].batches) for c in live if c.key in plans}
    running = set(stages)
    run = _Run(settings, runner, skips, refs, scenes, pilots)
    res, batches, stacks, final = run.res, run.batches, run.stacks, {}
    saved = 0
    for k, a_k in enumerate(spend):
        last = k == len(spend) - 1
        tasks = []
        for c in live:
            if c.key not in running:
                continue
            st_k = stages[c.key]
            lo = batches.get(c.key, 0)
            hi = st_k[min(k, len(st_k) - 1)] if not last else st_k[-1]
            B, spp = plans[c.key].batches, plans[c.key].spp
            seeds = batch_seeds(seed, c.key, "main", B)
            tasks += [Task(c.key, "main", i, c.spec, scenes[c.key], spp, seeds[i]) for i in range(lo, hi)]
            batches[c.key] = hi
            if last and "convergence" in c.checks:
                for lv in LEVELS:
                    tasks += [Task(c.key, level_purpose(lv), i, c.spec, scenes[c.key], level_spp(spp, lv), sd)
                              for i, sd in enumerate(batch_seeds(seed, c.key, level_purpose(lv), B))]
        res.update(runner.run(tasks, "batches" if last else f"batches (look {k + 1})"))
        look = [c for c in all_cases if c.key in running or (last and c.key not in final)]
        rows_k = []
        for c in look:
            rows_k += _case_rows(c, run, notes if last else [])
        if last:
            rows_k += [pair_row(p, stacks, skips, refs, alpha) for p in pairs]
            for a_case, b_case in comparisons:
                st = stacks.get(a_case.key)
                rows_k += [replace(r, spp=st.spp if st else None, batches=st.n if st else None)
                           for r in comparison_rows(a_case, b_case, stacks, skips, refs, settings)]
        rows_k = decide(rows_k, settings, alpha=a_k, m=m)
        if last:
            final["rest"] = rows_k
            break
        for key in list(running):
            rs = [r for r in rows_k if r.key == key]
            if _stops(rs, settings):
                running.discard(key)
                final[key] = rs
                saved += plans[key].batches - batches[key]
    rows = [r for key, rs in final.items() if key != "rest" for r in rs] + final["rest"]
    order = {c.name: i for i, c in enumerate(all_cases)}
    rows.sort(key=lambda r: order.get(r.case, len(order)))
    if saved:
        stopped = [k for k in final if k != "rest"]
        notes.append(f"sequential looks stopped {len(stopped)} cases early: {saved} planned batches not rendered")
    # ---- second look: more batches for the cases that could not see the target bias, if the
    # budget allows; the look is paid for in alpha (Bonferroni over the two looks: FWER <= alpha)
    extend = _extensions(rows, all_cases, batches, settings, prof, (alpha - look1) / max(m, 1))
    extend = {k: v for k, v in extend.items() if k in running}
    if extend:
        tasks = [Task(c.key, "main", i, c.spec, scenes[c.key], plans[c.key].spp, sd)
                 for c in all_cases if c.key in extend
                 for i, sd in enumerate(batch_seeds(seed, c.key, "main", extend[c.key])) if i >= batches[c.key]]
        res.update(runner.run(tasks, "second look"))
        new_rows = []
        for c in all_cases:
            if c.key in extend:
                batches[c.key] = extend[c.key]
                new_rows += _case_rows(c, run, [])
        new_rows = decide(new_rows, settings, alpha=alpha - look1, m=m)
        keys = set(extend)
        rows = [r for r in rows if r.key not in keys] + new_rows
        notes.append(f"second look (alpha {alpha - look1:g}) for {len(extend)} cases: {len(tasks)} batches added")
    images = {}
    if diagnostics_dir is not None:
        rows = write_diagnostics(rows, diagnostics_dir)
        images = write_case_images(all_cases, run.stacks, refs, Path(diagnostics_dir) / "cases")
    notes.append(f"{runner.rendered} batches rendered, {runner.reused} reused from the run store")
    data = {c.name: (run.stacks[c.key], refs[c.key][1]) for c in all_cases if c.key in run.stacks and c.key in refs}
    return Verdict(rows, alpha, settings.target_bias, run_id, time.perf_counter() - t0, notes, images, data)


@dataclass
class _Run:
    """What a run knows about its cases as it goes, keyed by case key: skip reasons, (entry,
    reference), scenes, pilot stacks, the main batches counted so far, every rendered batch,
    and the stacks the checks used."""
    settings: Settings
    runner: Runner
    skips: dict
    refs: dict
    scenes: dict
    pilots: dict
    batches: dict = field(default_factory=dict)
    res: dict = field(default_factory=dict)
    stacks: dict = field(default_factory=dict)


def _case_rows(c, run: _Run, notes: list) -> list:
    """The rows of one case from its main batches (the first ``run.batches[c.key]`` of them)."""
    settings, runner, skips, refs, scenes, pilots, res, stacks, batches = (
        run.settings, run.runner, run.skips, run.refs, run.scenes, run.pilots, run.res, run.stacks, run.batches)
    alpha = settings.alpha
    if skips[c.key]:
        return [replace(skip_row(c.name, chk, skips[c.key], alpha), key=c.key) for chk in c.checks]
    err = runner.errors.get(c.key)
    got = [res.get((c.key, "main", i)) for i in range(batches[c.key])] if c.key in batches else [None]
    if err or any(b is None for b in got):
        return [Row(c.name, CheckResult("render", math.nan, 0.0, alpha, False,
                                        f"renderer failed: {err or 'missing batches'}"), status="FAIL", key=c.key)]
    st = stacks[c.key] = stack(got)
    e, ref = refs[c.key]
    truncated = sum(b.meta.get("truncated_paths", 0) for b in got)
    if truncated:
        notes.append(f"{c.name}: {truncated} paths reached the hard depth cap (reported as bias)")
    return [replace(r, spp=st.spp, batches=st.n, key=c.key)
            for r in case_rows(CaseData(c, st, e, ref, scenes[c.key], pilots.get(c.key), res), settings)]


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

