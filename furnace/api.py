"""The Python API: validate a renderer from Python, with the command line's statistics.

    import furnace
    def render(scene, spp, seed):            # -> (H, W, 3) array, or a harness.Batch
        ...
    v = furnace.validate(render, scenes=["closed-furnace-0.9", "sphere-light-plane"])
    print(v.summary()); v.write_json("verdict.json"); assert v.passed

``renderer`` is a spec string (``"mitsuba"``, ``"cmd:..."``, ``"reference:brdf"``,
``"python:module:function"``), an object with ``render(scene, spp, seed)``, or such a
function. ``scenes`` are catalogue names, :class:`~analytic_scenes.model.Scene` objects
(no closed form: judged by the two-sample test against a second renderer, ``against``), or a
dict of name -> Scene. The run is the one ``furnace validate`` makes of the same settings
(same cases, plan, Holm over the run, INCONCLUSIVE where a test could not see
``target_bias``), stored in a run store like the CLI's, through the same lifecycle
(:class:`harness.lifecycle.RunLifecycle`). It sits above :mod:`reports` (the same layer as the
command line), so ``Validation`` writes JSON, JUnit and the HTML report with the CLI's writers.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import analytic_scenes as A
from harness.errors import FurnaceError
from harness.lifecycle import RunLifecycle
from harness.renderers import RendererSpec, make_renderer, object_spec
from harness.store import RunStore
from harness.suite import Settings, build_cases, registry, run_suite
from harness.suite.verdict import Verdict
from reports.record import clean, stored_result, write_json, write_junit

__all__ = ["validate", "Validation", "CHECKS", "scene_names"]

CHECKS = registry.names(theory=False)
"""Checks the API runs on any renderer: the image-mean test, the per-pixel tests (with
``independent_pixels``), error falling as N^-1/2. (An estimator theory knows, ours, also has
theory's variance checks: ``checks=None`` runs every check that applies to each case.)"""


@dataclass
class Validation:
    """What :func:`validate` returns: the verdict and where its files are.

    ``rows``: every row (case, check with statistic, p-value, bias and CI; status; detectable
    bias; z-map path in ``diagnostics`` for a failing per-pixel check); ``passed``: no row
    failed; ``verified``: some check ran; ``exit_code``: what ``furnace validate`` would exit
    with (0 pass, 1 fail, 3 inconclusive or nothing verified)."""
    verdict: Verdict
    result: dict
    store: RunStore
    settings: Settings

    @property
    def rows(self) -> list:
        return self.verdict.rows

    @property
    def passed(self) -> bool:
        return self.verdict.passed

    @property
    def verified(self) -> bool:
        return self.verdict.verified

    @property
    def exit_code(self) -> int:
        return self.verdict.exit_code

    @property
    def run_id(self) -> str:
        return self.verdict.run_id

    def counts(self) -> dict:
        return self.verdict.counts()

    def failures(self) -> list:
        return [r for r in self.rows if r.status == "FAIL"]

    def inconclusive(self) -> list:
        return [r for r in self.rows if r.status == "INCONCLUSIVE"]

    def summary(self) -> str:
        """One line per row that did not pass, then the counts."""
        lines = [row_text(r) for r in self.rows if r.status not in ("PASS", "SKIP")]
        n = self.counts()
        lines.append(f"{n['PASS']} passed, {n['FAIL']} failed, {n['INCONCLUSIVE']} inconclusive, {n['SKIP']} skipped "
                     f"(run {self.run_id}, store {self.store.root})")
        return "\n".join(lines)

    def write_json(self, path) -> Path:
        write_json(self.verdict, path)
        return Path(path)

    def write_junit(self, path) -> Path:
        write_junit(self.verdict, path)
        return Path(path)

    def write_report(self, out_dir) -> Path:
        """The HTML report of this run (``furnace report RUN_ID``) in ``out_dir``; returns index.html."""
        from reports.html import write_report
        return write_report([self.result], out_dir, store=self.store)


def row_text(r) -> str:
    """A row in one line: status, case, check, statistic, p (raw and Holm), bias with CI,
    detectable bias, the reason, the z-map."""
    c = r.check
    parts = [f"{r.status} {r.case}: {c.name}", f"statistic {c.statistic:.4g}", f"p {c.p_value:.3g}"]
    if r.adjusted_p is not None:
        parts.append(f"p (Holm) {r.adjusted_p:.3g}")
    if c.bias is not None and c.ci is not None:
        lo, hi = c.ci
        unit = "relative " if c.bias_unit == "relative" else ""
        parts.append(f"{unit}bias {c.bias:+.3g} [{lo:+.3g}, {hi:+.3g}]")
    if r.detectable is not None:
        parts.append(f"detectable bias {r.detectable:.3g}")
    if r.reason:
        parts.append(r.reason)
    elif c.message and r.status != "PASS":
        parts.append(c.message)
    if r.diagnostics:
        parts.append(f"z-map {r.diagnostics}")
    return "; ".join(parts)


def scene_names(scenes) -> tuple | None:
    """Catalogue names as given; Scene objects registered as user scenes (``user:NAME``)."""
    if scenes is None:
        return None
    if isinstance(scenes, (str, A.Scene)):
        scenes = [scenes]
    items = scenes.items() if isinstance(scenes, dict) else [(None, s) for s in scenes]
    out = []
    for name, s in items:
        if isinstance(s, A.Scene):
            try:
                out.append(A.user.register(s, name))
            except A.SceneError as e:
                raise FurnaceError(str(e)) from None
        elif isinstance(s, str) and name is None:
            out.append(s)
        else:
            raise FurnaceError(f"scenes: expected catalogue names or Scene objects, got {s!r}")
    return tuple(dict.fromkeys(out))


def _spec(renderer, name, independent_pixels, pixel_filter) -> RendererSpec:
    if isinstance(renderer, RendererSpec):
        return renderer
    if isinstance(renderer, str):
        spec = RendererSpec.parse(renderer, display=name, independent_pixels=independent_pixels,
                                  pixel_filter=pixel_filter)
        make_renderer(spec)                        # a bad spec fails here, in one line
        return spec
    return object_spec(renderer, name=name, independent_pixels=independent_pixels, pixel_filter=pixel_filter)


def validate(renderer, scenes=None, *, checks=None, alpha: float = 0.01, target_bias: float = 0.01,
             tolerance: float = 0.0, against: str = "closed-form", profile: str = "quick", seed: int = 0,
             name: str | None = None, independent_pixels: bool | None = None, pixel_filter: str | None = None,
             consistent: bool = False, store=None,
             workers: int | None = None, executor=None, diagnostics: bool = True) -> Validation:
    """Runs ``renderer`` through the checks on ``scenes`` (default: every catalogue scene) and
    decides them together (Holm at ``alpha``). ``checks``: a subset of :data:`CHECKS` (default
    the image-mean and per-pixel tests); ``target_bias``: the relative bias each bias test must be
    able to see (99% power) to PASS; ``tolerance``: test |bias| > tolerance instead;
    ``against``: 'closed-form', or 'reference' / 'mitsuba' for two-sample tests too;
    ``independent_pixels``: the renderer's pixels are independent (a box filter), so the per-pixel
    tests combine; ``pixel_filter``: how the renderer filters pixels (``"gaussian:0.5"``, ...; see
    :mod:`analytic_scenes.filters`; default box); ``consistent``: the estimator is consistent
    rather than unbiased, judged by the consistency check (UNBIASED, CONSISTENT with its rate,
    INCONSISTENT); ``store``: the run store's directory (default ``$FURNACE_HOME`` or
    ``.furnace``); ``executor``: a :class:`harness.dask.DaskExecutor` or None (local processes);
    ``diagnostics``: write z-maps and per-case EXRs into the store. A bad argument raises
    :class:`~harness.errors.FurnaceError` before anything renders."""
    spec = _spec(renderer, name, independent_pixels, pixel_filter)
    settings = Settings(command="suite" if spec.adapter.capabilities.theory else "validate", renderer=spec,
                        scenes=scene_names(scenes), against=against, alpha=alpha, target_bias=target_bias,
                        tolerance=tolerance, profile=profile, seed=seed, consistent=consistent)
    plan = build_cases(settings)
    if checks is not None:
        plan = _with_checks(plan, checks, spec)
    if not plan:
        raise FurnaceError("nothing to run: no case matches the chosen scenes")
    st = RunStore(store)
    life = RunLifecycle(st, settings.command, settings.key(), convert=False)
    with life.running() as run_id:
        verdict = run_suite(plan.cases, plan.pairs, plan.comparisons, settings=settings, store=st, run_id=run_id,
                            workers=workers, executor=executor,
                            diagnostics_dir=st.diagnostics_dir(run_id) if diagnostics else None)
    from harness.bench import machine
    result = clean(stored_result(verdict, settings, plan, f"furnace.validate {spec.text}", machine()))
    life.finish(result, verdict.exit_code, verdict.counts())
    return Validation(verdict, result, st, settings)


def _with_checks(plan, checks, spec):
    if isinstance(checks, str):
        checks = (checks,)
    checks = tuple(checks)
    allowed = registry.names(theory=spec.adapter.capabilities.theory)
    bad = [c for c in checks if c not in allowed]
    if bad or not checks:
        raise FurnaceError(f"checks: unknown {bad or 'empty list'}; choose from {', '.join(allowed)}")
    def chosen(c):
        return c if not A.get(c.scene).closed_form else replace(c, checks=checks)
    tested = {c.key for c in plan.cases}
    comparisons = [(chosen(a) if a.key in tested else a, b) for a, b in plan.comparisons]
    return type(plan)([chosen(c) for c in plan.cases], plan.pairs, comparisons)
