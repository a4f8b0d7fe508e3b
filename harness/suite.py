"""The suite: a declarative list of cases, each a scene x renderer x checks,
planned from a pilot run, decided together with Holm at the suite's alpha.

A :class:`Case` names a catalogue scene, a renderer spec and the checks to
run; a :class:`Pair` compares the per-sample variances of two cases where
theory orders them. ``run_suite`` renders the pilot, plans the batches
(``plan_samples``), renders them (stored at once, resumable), runs the checks
and applies Holm-Bonferroni over every statistical p-value of the suite.
Deterministic checks (finite samples, zero variance) decide on their own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

import analytic_scenes as A
from estimators import applicable, get_variant
from estimators.theory import finite_variance

from .batch import stack
from .runner import Runner, Task, batch_seeds, case_key
from .stats import checks, multiple, power
from .stats.result import CheckResult
from .store import RunStore

__all__ = ["reference_for", "Case", "Pair", "Profile", "PROFILES", "build_suite", "run_suite", "Verdict", "Row"]

CHECKS = ("unbiased", "pixels", "variance", "zero-variance", "convergence")


@dataclass(frozen=True)
class Case:
    scene: str
    renderer: str
    checks: tuple = ("unbiased", "pixels")
    size: int = 16
    label: str = ""
    skip: str = ""                     # a reason known before rendering (e.g. not expressible)
    independent_pixels: bool = True    # does the renderer guarantee independent pixels?

    @property
    def variant(self) -> str | None:
        if self.renderer.startswith("reference:"):
            return self.renderer[len("reference:"):].split("?")[0]
        return None

    @property
    def name(self) -> str:
        return self.label or f"{self.scene} / {self.renderer.removeprefix('reference:')}"

    @property
    def key(self) -> str:
        return case_key(self.scene, self.renderer, self.size)


@dataclass(frozen=True)
class Pair:
    """Theory says var(lo) <= var(hi) + margin ('veach': Veach's balance-heuristic bound)."""
    lo: Case
    hi: Case
    margin: str = "zero"

    @property
    def name(self) -> str:
        return f"{self.lo.name}  <=  {self.hi.renderer.removeprefix('reference:')}"


@dataclass(frozen=True)
class Profile:
    name: str
    batches: int
    pilot_batches: int
    pilot_spp: int
    max_spp: int
    min_spp: int
    size: int


PROFILES = {
    "quick": Profile("quick", batches=12, pilot_batches=4, pilot_spp=8, max_spp=256, min_spp=8, size=12),
    "full": Profile("full", batches=24, pilot_batches=4, pilot_spp=32, max_spp=8192, min_spp=32, size=24),
}


@dataclass(frozen=True)
class Row:
    case: str
    check: CheckResult
    adjusted_p: float | None = None
    status: str = "PASS"          # PASS / FAIL / SKIP
    diagnostics: str = ""


@dataclass
class Verdict:
    rows: list
    alpha: float
    target_bias: float
    run_id: str
    seconds: float = 0.0
    notes: list = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(r.status != "FAIL" for r in self.rows)

    def counts(self) -> dict:
        out = {"PASS": 0, "FAIL": 0, "SKIP": 0}
        for r in self.rows:
            out[r.status] += 1
        return out


def _ref_case(scene, variant, checks_=("unbiased", "pixels"), **kw):
    return Case(scene, f"reference:{variant}", checks_, **kw)


def build_suite(renderer: str | None = None, *, scenes=None, estimators=None, profile: str = "quick"):
    """Cases and pairs. Without ``renderer`` the reference tracer's own suite
    (theory checks included); with one, the unbiasedness checks of that
    renderer on every scene it can render."""
    prof = PROFILES[profile]
    names = list(scenes) if scenes else A.names()
    if renderer is not None and not renderer.startswith("reference:"):
        return [Case(s, renderer, ("unbiased", "pixels"), prof.size) for s in names], []
    if renderer is not None:                    # reference:<variant>[?options]: that estimator
        estimators = [renderer[len("reference:"):] or "mis-power"]
    if estimators:
        cases = [Case(s, f"reference:{v}", _auto_checks(s, v), prof.size) for s in names for v in estimators]
        return cases, []
    cases: list[Case] = []
    pairs: list[Pair] = []
    sz = prof.size
    if profile == "quick":
        plan = {
            "open-furnace-diffuse": ["uniform", "brdf", "light", "mis-balance", "brdf-rr-albedo",
                                     "uniform-rr-albedo", "brdf-nrr"],
            "closed-furnace-0.5": ["brdf-rr-albedo", "light-rr-albedo", "mis-power", "light-nrr?max_depth=12"],
            "closed-furnace-0.9": ["brdf-rr-albedo", "mis-balance-rr-weight"],
            "closed-furnace-0.99": ["brdf-rr-albedo"],
            "mirror-furnace": ["mis-power"],
            "dielectric-furnace": ["brdf-nrr", "mis-power"],
            "mixture-furnace": ["brdf-nrr", "uniform"],
            "phong-furnace": ["mis-power"],
            "ggx-furnace": ["mis-power", "brdf"],
            "sphere-light-plane": ["light", "mis-balance", "mis-power-solid-angle"],
            "rect-lights-plane": ["light-power-pick", "light-uniform-pick", "mis-balance-all-lights"],
            "disk-light-plane": ["mis-power"],
            "point-light-sphere": ["light"],
        }
    else:
        from estimators import variant_names
        plan = {s: [v + ("?max_depth=12" if s.startswith("closed-furnace") and get_variant(v).rr == "none" else "")
                    for v in variant_names()] for s in A.names()}
    for s in names:
        for v in plan.get(s, []):
            cases.append(Case(s, f"reference:{v}", _auto_checks(s, v), sz))
    if "open-furnace-diffuse" in names:
        cases.append(Case("open-furnace-diffuse", "reference:uniform", ("convergence",), sz, "open-furnace-diffuse / uniform (rate)"))
        pairs.append(Pair(_ref_case("open-furnace-diffuse", "brdf-rr-albedo", (), size=sz),
                          _ref_case("open-furnace-diffuse", "uniform-rr-albedo", (), size=sz)))
    if "sphere-light-plane" in names:
        lo = _ref_case("sphere-light-plane", "mis-balance?pixel=center", (), size=sz)
        for single in ("light?pixel=center", "brdf?pixel=center"):
            pairs.append(Pair(lo, _ref_case("sphere-light-plane", single, (), size=sz), "veach"))
        cases.append(Case("sphere-light-plane", "reference:mis-power", ("convergence",), sz, "sphere-light-plane / mis-power (rate)"))
    return cases, pairs


def _auto_checks(scene: str, variant: str) -> tuple:
    e = A.get(scene)
    out = ["unbiased", "pixels"]
    if variant.split("?")[0] in e.variances and "?" not in variant:
        out.append("variance")
    if exact_by_theory(scene, variant):
        out = ["zero-variance"]
    return tuple(out)


def exact_by_theory(scene: str, variant: str) -> bool:
    """Estimators that theory says are exact on a scene (zero variance).

    Cosine sampling without RR on a convex Lambertian or lossless furnace;
    any estimator on the mirror furnace whose RR starts after the one bounce;
    in the closed furnace without RR, cosine sampling (throughput rho^k) and
    area light sampling (rho Le per vertex) are deterministic, and so is their
    MIS combination: from a point of the sphere both have the same density,
    cos_x / pi = d / (2 pi R) = d^2 / (cos_y 4 pi R^2), so every weight is 1/2
    (balance and power alike) and every term constant."""
    cfg = _config_of(Case(scene, f"reference:{variant}"))
    if scene in ("open-furnace-diffuse", "mirror-furnace", "dielectric-furnace", "mixture-furnace"):
        if cfg.rr == "none" and cfg.direction == "brdf" and cfg.emission == "implicit":
            return True
    if scene == "mirror-furnace" and cfg.rr in ("throughput", "none") and cfg.rr_depth > 2:
        return True
    if scene.startswith("closed-furnace") and cfg.rr == "none" and cfg.direction == "brdf" \
            and cfg.sphere_sampling == "area":
        return True
    return False


# ------------------------------------------------------------------ running
def _config_of(case: Case):
    """The estimator config of a reference-tracer case, options included."""
    if not case.renderer.startswith("reference:"):
        return None
    base, _, q = case.renderer[len("reference:"):].partition("?")
    cfg = get_variant(base)
    if q:
        from .renderers import _typed
        from urllib.parse import parse_qsl
        cfg = cfg.replace(**{k: _typed(x) for k, x in parse_qsl(q)})
    return cfg


def _reference(case: Case, scene):
    e = A.get(case.scene)
    return e, reference_for(e, scene, _config_of(case))


def _theory_config(case: Case):
    """An EstimatorConfig with the same path-sampling and RR behaviour as the
    case's renderer, where known: the reference tracer's own; Mitsuba's
    ``path``/``ptracer`` use BSDF sampling with the throughput RR rule
    q = min(max beta, 0.95) from ``rr_depth`` (default 5)."""
    cfg = _config_of(case)
    if cfg is not None:
        return cfg
    if case.renderer.startswith(("mitsuba:path", "mitsuba:ptracer")) or case.renderer in ("mitsuba", "mitsuba:"):
        from urllib.parse import parse_qsl
        q = dict(parse_qsl(case.renderer.partition("?")[2]))
        return get_variant("mis-power").replace(rr_depth=int(q.get("rr_depth", 5)))
    return None


def _skip_reason(case: Case, scene) -> str:
    cfg = _config_of(case)
    if cfg is None:
        tc = _theory_config(case)
        if tc is not None:
            ok, why = finite_variance(scene, tc)
            if not ok:
                return why + " (Mitsuba's RR rule; the batch-means test is not calibrated)"
        return ""
    e = A.get(case.scene)
    if cfg.rr == "none" and _closed(scene) and e.truncated is None:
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
    if not ok and any(c in case.checks for c in ("unbiased", "pixels", "variance", "convergence")):
        return why + " (the batch-means test is not calibrated)"
    return ""


def _closed(scene) -> bool:
    return any(o.shape.kind == "sphere" and o.shape.inward for o in scene.objects)


def reference_for(entry, scene, cfg):
    """The closed form an estimator must match: the pixel measurement it
    uses, truncated at max_depth for estimators without RR where known."""
    ref = entry.reference(scene, cfg.pixel if cfg is not None else "box")
    if cfg is not None and cfg.rr == "none" and entry.truncated is not None:
        ref = replace(ref, value=entry.truncated(scene, cfg.max_depth))
    return ref


def _per_sample_var_of_g(pilot, ref):
    """Per-sample variance of the image-mean statistic, from the pilot's
    per-sample variances when available (pixels independent), else from the
    spread of the pilot batch means."""
    mask = ref.mask
    r = ref.value[mask].sum(0)
    rel = r > 0
    if pilot.variances is not None:
        v = pilot.variances[:, mask, :].mean(0).sum(0)        # (3,)
        if rel.any():
            return float(np.sum(v[rel] / r[rel] ** 2) / rel.sum() ** 2)
        return float(np.sum(v) / 9)
    g, _, _ = checks._per_batch_relative(pilot.means, ref.value, mask)
    return float(np.var(g, ddof=1) * pilot.spp) if len(g) > 1 else math.inf


def run_suite(cases, pairs=(), comparisons=(), *, alpha: float = 0.01, target_bias: float = 0.01, profile: str = "quick",
              store: RunStore, run_id: str, run_seed: int = 0, workers: int | None = None,
              tolerance: float = 0.0, progress: bool = True, diagnostics_dir=None) -> Verdict:
    import time
    t0 = time.perf_counter()
    prof = PROFILES[profile]
    runner = Runner(store, run_id, workers=workers, progress=progress)
    # one entry per (scene, renderer, size): a case used by a pair and by itself
    # is rendered once, with the union of their checks
    merged: dict[str, Case] = {}
    for c in list(cases) + [p.lo for p in pairs] + [p.hi for p in pairs] + [x for cp in comparisons for x in cp]:
        if c.key in merged:
            old = merged[c.key]
            merged[c.key] = replace(old, checks=tuple(dict.fromkeys(old.checks + c.checks)))
        else:
            merged[c.key] = c
    all_cases = list(merged.values())
    scenes = {c.key: A.get(c.scene).scene(c.size, c.size) for c in all_cases}
    refs, skips = {}, {}
    for c in all_cases:
        skips[c.key] = c.skip or _skip_reason(c, scenes[c.key])
        if not skips[c.key]:
            refs[c.key] = _reference(c, scenes[c.key])
    live = [c for c in all_cases if not skips[c.key]]
    # ---- pilot
    tasks = []
    for c in live:
        for i, sd in enumerate(batch_seeds(run_seed, c.key, "pilot", prof.pilot_batches)):
            tasks.append(Task(c.key, "pilot", i, c.renderer, scenes[c.key], prof.pilot_spp, sd))
    pil = runner.run(tasks, "pilot")
    pilots, plan, notes = {}, {}, []
    n_stat = max(1, sum(len(c.checks) for c in live) + len(pairs))
    alpha_plan = alpha / n_stat                       # Holm's strictest threshold: conservative plan
    for c in live:
        got = [pil.get((c.key, "pilot", i)) for i in range(prof.pilot_batches)]
        if any(b is None for b in got):
            continue
        pilots[c.key] = stack(got)
        var_g = _per_sample_var_of_g(pilots[c.key], refs[c.key][1])
        if not math.isfinite(var_g):
            spp = prof.max_spp
        else:
            _, spp = power.plan_samples(var_g, target_bias, alpha_plan, batches=prof.batches, min_spp=prof.min_spp)
        if "convergence" in c.checks:
            spp = max(spp, 64)
        if "pixels" in c.checks and pilots[c.key].skewness:
            # enough samples per pixel for near-normal pixel means, if the profile allows
            need = (pilots[c.key].skewness / checks.MAX_MEAN_SKEW) ** 2 / prof.batches
            spp = max(spp, int(math.ceil(need)))
        plan[c.key] = min(spp, prof.max_spp)
    # ---- main batches (and convergence levels)
    tasks = []
    for c in live:
        if c.key not in plan:
            continue
        spp = plan[c.key]
        for i, sd in enumerate(batch_seeds(run_seed, c.key, "main", prof.batches)):
            tasks.append(Task(c.key, "main", i, c.renderer, scenes[c.key], spp, sd))
        if "convergence" in c.checks:
            for lv in (1, 2):
                s_l = max(1, spp // 4**lv)
                for i, sd in enumerate(batch_seeds(run_seed, c.key, f"level{lv}", prof.batches)):
                    tasks.append(Task(c.key, f"level{lv}", i, c.renderer, scenes[c.key], s_l, sd))
    res = runner.run(tasks, "batches")
    # ---- checks
    rows: list[Row] = []
    stacks = {}
    for c in all_cases:
        if skips[c.key]:
            for chk in c.checks:
                rows.append(Row(c.name, CheckResult.skip(chk, skips[c.key], alpha), status="SKIP"))
            continue
        err = runner.errors.get(c.key)
        got = [res.get((c.key, "main", i)) for i in range(prof.batches)]
        if err or any(b is None for b in got):
            rows.append(Row(c.name, CheckResult("render", math.nan, 0.0, alpha, False,
                                                f"renderer failed: {err or 'missing batches'}"), status="FAIL"))
            continue
        st = stack(got)
        stacks[c.key] = st
        e, ref = refs[c.key]
        rows.append(Row(c.name, checks.nonfinite_check(st.nonfinite, st.n * st.spp * ref.mask.size)))
        if not c.renderer.startswith("reference:"):
            rows.append(Row(c.name, checks.seed_check(st.means, st.seeds, ref.value, ref.mask)))
        truncated = sum(b.meta.get("truncated_paths", 0) for b in got)
        if truncated:
            notes.append(f"{c.name}: {truncated} paths reached the hard depth cap (reported as bias)")
        for chk in c.checks:
            rows += _run_check(chk, c, st, e, ref, scenes[c.key], pilots.get(c.key), res, prof, alpha, tolerance,
                               target_bias)
    for p in pairs:
        a, b = stacks.get(p.lo.key), stacks.get(p.hi.key)
        if skips.get(p.lo.key) or skips.get(p.hi.key):
            rows.append(Row(p.name, CheckResult.skip("variance-order", skips[p.lo.key] or skips[p.hi.key], alpha),
                            status="SKIP"))
            continue
        if a is None or b is None or a.variances is None or b.variances is None:
            rows.append(Row(p.name, CheckResult.skip("variance-order", "needs per-sample variances of both", alpha),
                            status="SKIP"))
            continue
        _, ref = refs[p.lo.key]
        margin = 0.0
        if p.margin == "veach":
            # one sample per technique: V_bal <= V_i + (1/min n_i - 1/sum n_i) mu^2 = V_i + mu^2 / 2
            margin = float(np.mean(ref.value[ref.mask] ** 2) / 2)
        r = checks.variance_ordering(a.variances, b.variances, ref.mask, alpha, margin=margin,
                                     name="variance-order" + ("-veach" if p.margin == "veach" else ""))
        rows.append(Row(p.name, r))
    for a_case, b_case in comparisons:
        a, b = stacks.get(a_case.key), stacks.get(b_case.key)
        label = f"{a_case.name}  vs  {b_case.renderer}"
        if a is None or b is None:
            why = skips.get(a_case.key) or skips.get(b_case.key) or "a side failed to render"
            rows.append(Row(label, CheckResult.skip("welch", why, alpha), status="SKIP"))
            continue
        mask = refs[a_case.key][1].mask
        rows.append(Row(label, checks.welch_global(a.means, b.means, mask, alpha, tolerance=tolerance)))
        if a_case.independent_pixels:
            rows.append(Row(label, checks.welch_pixels(a.means, b.means, mask, alpha)))
    # ---- Holm over the suite's statistical p-values
    stat_idx = [i for i, r in enumerate(rows) if r.status != "SKIP" and r.check.alpha > 0]
    reject, adj = multiple.holm([rows[i].check.p_value if np.isfinite(rows[i].check.p_value) else 0.0
                                 for i in stat_idx], alpha)
    for j, i in enumerate(stat_idx):
        rows[i] = replace(rows[i], adjusted_p=float(adj[j]), status="FAIL" if reject[j] else "PASS")
    for i, r in enumerate(rows):
        if r.status != "SKIP" and r.check.alpha == 0:
            rows[i] = replace(r, status="PASS" if r.check.passed else "FAIL")
    if diagnostics_dir is not None:
        rows = _write_diagnostics(rows, diagnostics_dir)
    notes.append(f"{runner.rendered} batches rendered, {runner.reused} reused from the run store")
    return Verdict(rows, alpha, target_bias, run_id, time.perf_counter() - t0, notes)


def _run_check(chk, c, st, e, ref, scene, pilot, res, prof, alpha, tolerance, target_bias) -> list[Row]:
    if chk == "unbiased":
        r = checks.global_mean_test(st.means, ref.value, ref.mask, alpha, tolerance=tolerance)
        if r.detectable_bias is not None and r.detectable_bias > target_bias + tolerance:
            r = replace(r, message=r.message + f"; target {target_bias:g} not reached (spp capped at {st.spp})")
        return [Row(c.name, r)]
    if chk == "pixels":
        if pilot is None:
            return [Row(c.name, CheckResult.skip("pixels", "no pilot", alpha), status="SKIP")]
        if not c.independent_pixels:
            return [Row(c.name, CheckResult.skip("pixels", "the renderer does not guarantee independent pixels "
                                                           "(--independent-pixels to combine pixel tests)", alpha),
                        status="SKIP")]
        skew = pilot.skewness
        if skew is None:
            # no third moments: the pooled skewness of standardised batch means of
            # the main batches, scaled to one sample (a single number for the image)
            skew = st.batch_mean_skewness() * math.sqrt(st.spp)
        ok, why = checks.pixel_skew_ok(skew, st.n * st.spp)
        if not ok:
            return [Row(c.name, CheckResult.skip("pixels", why, alpha), status="SKIP")]
        testable = checks.testable_pixels(pilot.means, ref.value, ref.mask, pilot.variances, st.spp)
        chi, mz = checks.pixel_tests(st.means, ref.value, ref.mask, alpha, testable=testable)
        return [Row(c.name, chi), Row(c.name, mz)]
    if chk == "variance":
        sig = e.variance(c.variant, scene, ref.measurement)
        if st.variances is None:
            return [Row(c.name, CheckResult.skip("variance", "renderer reports no per-sample moments", alpha),
                        status="SKIP")]
        if not np.any(sig[ref.mask] > 0):
            return [Row(c.name, checks.zero_variance(st.means, st.variances, ref.value, ref.mask))]
        return [Row(c.name, checks.variance_test(st.variances, sig, ref.mask, alpha))]
    if chk == "zero-variance":
        return [Row(c.name, checks.zero_variance(st.means, st.variances, ref.value, ref.mask))]
    if chk == "convergence":
        levels = []
        for lv in (2, 1):
            got = [res.get((c.key, f"level{lv}", i)) for i in range(prof.batches)]
            if any(b is None for b in got):
                return [Row(c.name, CheckResult.skip("convergence", "missing level batches", alpha), status="SKIP")]
            s = stack(got)
            levels.append((s.spp, s.means))
        levels.append((st.spp, st.means))
        return [Row(c.name, checks.convergence_rate(levels, ref.value, ref.mask, alpha))]
    raise ValueError(f"unknown check {chk!r}")


def _write_diagnostics(rows, out_dir):
    from pathlib import Path
    from reports.exr import write_zmap
    out = []
    d = Path(out_dir)
    for r in rows:
        if r.status == "FAIL" and "z" in r.check.maps:
            d.mkdir(parents=True, exist_ok=True)
            safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in f"{r.case}-{r.check.name}")
            path = write_zmap(r.check.maps["z"], d / f"{safe}.exr")
            r = replace(r, diagnostics=str(path))
        out.append(r)
    return out
