"""``run_suite``: pilot, plan, batches, checks, one decision.

Renders each case's pilot, plans its batches (:mod:`.plan`), renders them
(stored at once, resumable), runs the checks (:mod:`.verdict`) and applies
Holm-Bonferroni over every statistical p-value of the run.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import analytic_scenes as A

from ..batch import stack
from ..runner import Observer, Runner, Task, batch_seeds
from ..stats.result import CheckResult
from ..store import RunStore
from .applicability import reference_for, skip_reason
from .cases import PROFILES
from .plan import LEVELS, level_purpose, level_spp, plan_spp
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
              workers: int | None = None, observer: Observer | None = None, diagnostics_dir=None) -> Verdict:
    t0 = time.perf_counter()
    prof = PROFILES[settings.profile]
    alpha, seed = settings.alpha, settings.seed
    runner = Runner(store, run_id, workers=workers, observer=observer)
    all_cases = _merge(cases, pairs, comparisons)
    scenes = {c.key: A.get(c.scene).scene(c.size, c.size) for c in all_cases}
    refs, skips = {}, {}
    for c in all_cases:
        skips[c.key] = c.skip or skip_reason(c, scenes[c.key])
        if not skips[c.key]:
            e = A.get(c.scene)
            refs[c.key] = e, reference_for(e, scenes[c.key], c.spec.config())
    live = [c for c in all_cases if not skips[c.key]]
    # ---- pilot
    tasks = [Task(c.key, "pilot", i, c.spec, scenes[c.key], prof.pilot_spp, sd)
             for c in live for i, sd in enumerate(batch_seeds(seed, c.key, "pilot", prof.pilot_batches))]
    pil = runner.run(tasks, "pilot")
    pilots, plan, notes = {}, {}, []
    n_stat = max(1, sum(len(c.checks) for c in live) + len(pairs))
    alpha_plan = alpha / n_stat                       # Holm's strictest threshold: conservative plan
    for c in live:
        got = [pil.get((c.key, "pilot", i)) for i in range(prof.pilot_batches)]
        if any(b is None for b in got):
            continue
        pilots[c.key] = stack(got)
        plan[c.key] = plan_spp(c, pilots[c.key], refs[c.key][1], prof, alpha_plan, settings.target_bias)
    # ---- main batches (and convergence levels)
    tasks = []
    for c in live:
        if c.key not in plan:
            continue
        spp = plan[c.key]
        tasks += [Task(c.key, "main", i, c.spec, scenes[c.key], spp, sd)
                  for i, sd in enumerate(batch_seeds(seed, c.key, "main", prof.batches))]
        if "convergence" in c.checks:
            for lv in LEVELS:
                tasks += [Task(c.key, level_purpose(lv), i, c.spec, scenes[c.key], level_spp(spp, lv), sd)
                          for i, sd in enumerate(batch_seeds(seed, c.key, level_purpose(lv), prof.batches))]
    res = runner.run(tasks, "batches")
    # ---- checks
    rows: list[Row] = []
    stacks = {}
    for c in all_cases:
        if skips[c.key]:
            rows += [skip_row(c.name, chk, skips[c.key], alpha) for chk in c.checks]
            continue
        err = runner.errors.get(c.key)
        got = [res.get((c.key, "main", i)) for i in range(prof.batches)]
        if err or any(b is None for b in got):
            rows.append(Row(c.name, CheckResult("render", math.nan, 0.0, alpha, False,
                                                f"renderer failed: {err or 'missing batches'}"), status="FAIL"))
            continue
        st = stacks[c.key] = stack(got)
        e, ref = refs[c.key]
        truncated = sum(b.meta.get("truncated_paths", 0) for b in got)
        if truncated:
            notes.append(f"{c.name}: {truncated} paths reached the hard depth cap (reported as bias)")
        rows += case_rows(CaseData(c, st, e, ref, scenes[c.key], pilots.get(c.key), res), prof, settings)
    rows += [pair_row(p, stacks, skips, refs, alpha) for p in pairs]
    for a_case, b_case in comparisons:
        rows += comparison_rows(a_case, b_case, stacks, skips, refs, settings)
    rows = decide(rows, alpha)
    if diagnostics_dir is not None:
        rows = write_diagnostics(rows, diagnostics_dir)
    notes.append(f"{runner.rendered} batches rendered, {runner.reused} reused from the run store")
    return Verdict(rows, alpha, settings.target_bias, run_id, time.perf_counter() - t0, notes)
