"""Cases and profiles, and the one builder of a run's cases.

A :class:`Case` is a catalogue scene x a renderer x the checks to run; a
:class:`Pair` compares the per-sample variances of two cases where theory
orders them; a comparison is a two-sample test of a case against our
tracer. ``furnace suite`` and ``furnace validate`` build all three through
:func:`build_cases`, so their cases, skips and checks follow the same rules.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import analytic_scenes as A
from estimators import get_variant, variant_names

from ..errors import FurnaceError
from ..renderers.spec import RendererSpec
from ..runner import case_key
from .applicability import renderer_skip, skip_reason
from . import registry
from .settings import Settings

__all__ = ["Case", "Pair", "Profile", "PROFILES", "Cases", "build_cases", "check_names", "default_checks"]


@dataclass(frozen=True)
class Case:
    scene: str
    spec: RendererSpec
    checks: tuple = ("unbiased", "pixels")
    size: int = 16
    label: str = ""
    skip: str = ""                     # a reason known before rendering (e.g. not expressible)
    depth: int | None = None           # judged against the closed form truncated at this many vertices
    spp: int | None = None             # every batch at this spp (the planner chooses the number of batches)
    target: float | None = None        # the detectable bias its plan aims at (None: the run's target)

    def __post_init__(self):
        if not isinstance(self.spec, RendererSpec):
            object.__setattr__(self, "spec", RendererSpec.parse(self.spec))

    @property
    def renderer(self) -> str:
        return self.spec.text

    @property
    def variant(self) -> str | None:
        """The estimator's name as the catalogue keys its closed-form variances (ours), else None."""
        return self.spec.adapter.estimator_name(self.spec)

    @property
    def independent_pixels(self) -> bool:
        return self.spec.independent_pixels

    @property
    def name(self) -> str:
        return self.label or f"{self.scene} / {self.spec.display or self.spec.label}"

    @property
    def key(self) -> str:
        extra = tuple(f"{k}={v}" for k, v in (("depth", self.depth), ("spp", self.spp)) if v is not None)
        return case_key(self.scene, self.spec.text, self.size, *extra)


@dataclass(frozen=True)
class Pair:
    """Theory says var(lo) <= var(hi) + margin ('veach': Veach's balance-heuristic bound)."""
    lo: Case
    hi: Case
    margin: str = "zero"

    @property
    def name(self) -> str:
        return f"{self.lo.name}  <=  {self.hi.spec.display or self.hi.spec.label}"


@dataclass(frozen=True)
class Profile:
    """Budgets of a run. ``batch_choices``: the numbers of main batches the planner may choose;
    ``pilot_batches``: pilot batches of a renderer that reports per-sample moments (ours),
    ``pilot_batches_means``: of one that reports images only (its variance comes from the spread
    of batch means, so it needs more of them), and ``batch_choices_means`` its batch counts (at
    least ``checks.JOHNSON_MIN_BATCHES``: its batch means' shape is unknown, and the skewness-
    corrected test needs that many); ``max_spp``: the cap per batch; ``min_spp``: the floor per
    batch for a renderer that reports per-sample moments (quick: 4, so that a cheap case takes 64
    batches of 5 spp rather than 32 of 10: the t quantiles cost 1.10x the information limit at 64
    batches, 1.22x at 32; over seeds 1-6 the median samples per verdict went from 1.23x to 1.19x
    n*; since the bias test pools its spread over independent pixels the batch count costs
    almost no samples, and such cases take the fewest batches at more spp),
    ``min_spp_means`` for one that reports images only (its batch means' shape is unknown:
    at 4 spp a clamped LuxCore's were far from normal, and its -89% bias INCONCLUSIVE)."""
    name: str
    batch_choices: tuple
    batch_choices_means: tuple
    pilot_batches: int
    pilot_batches_means: int
    pilot_spp: int
    max_spp: int
    min_spp: int
    size: int
    min_spp_means: int = 0

    def floor_spp(self, spec) -> int:
        """The fewest spp per batch for this renderer (see the class)."""
        return self.min_spp if spec.adapter.capabilities.moments else max(self.min_spp, self.min_spp_means)

    def pilots(self, spec) -> int:
        return self.pilot_batches if spec.adapter.capabilities.moments else self.pilot_batches_means

    def choices(self, spec) -> tuple:
        return self.batch_choices if spec.adapter.capabilities.moments else self.batch_choices_means


PROFILES = {
    "quick": Profile("quick", batch_choices=(12, 16, 24, 32, 48, 64), batch_choices_means=(24, 32, 48, 64), pilot_batches=4,
                     pilot_batches_means=8, pilot_spp=8, max_spp=4096, min_spp=4, size=12, min_spp_means=8),
    "full": Profile("full", batch_choices=(24, 32, 48, 64, 96, 128), batch_choices_means=(32, 48, 64, 96), pilot_batches=4,
                    pilot_batches_means=8, pilot_spp=32, max_spp=8192, min_spp=32, size=24),
    # furnace stress: many members, some with 10^4 bounces a path; smaller caps (a member that needs
    # more says so: INCONCLUSIVE with the samples it would need)
    "stress": Profile("stress", batch_choices=(12, 16, 24), batch_choices_means=(24, 32), pilot_batches=4,
                      pilot_batches_means=8, pilot_spp=8, max_spp=512, min_spp=8, size=12),
}

# the reference tracer's quick suite: per scene, the estimators that say the most about it
QUICK_PLAN = {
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
    "ggx-correlated-furnace": ["brdf"],
    "schlick-furnace": ["brdf", "mis-power"],
    "sphere-light-plane": ["light", "mis-balance", "mis-power-solid-angle"],
    "rect-lights-plane": ["light-power-pick", "light-uniform-pick", "mis-balance-all-lights"],
    "disk-light-plane": ["mis-power"],
    "point-light-sphere": ["light"],
}


def _full_plan() -> dict:
    """Every variant on every scene; variants without RR are truncated at 12 vertices in the
    closed furnaces (and compared with the truncated closed form)."""
    return {s: [v + ("?max_depth=12" if s.startswith("closed-furnace") and get_variant(v).rr == "none" else "")
                for v in variant_names()] for s in A.names()}


@dataclass(frozen=True)
class Cases:
    cases: list
    pairs: list
    comparisons: list

    def __bool__(self) -> bool:
        return bool(self.cases or self.pairs)


def check_names(settings: Settings) -> None:
    """Unknown scenes and estimators are refused before anything runs (FurnaceError)."""
    for s in settings.scenes or ():
        try:
            A.get(s)
        except A.UnknownSceneError as e:
            raise FurnaceError(str(e)) from None
    for v in settings.estimators or ():
        RendererSpec.parse(f"reference:{v}").config()


USER_SCENE_ESTIMATORS = ("brdf", "light", "mis-balance")
"""Our estimators compared with our mis-power on a user scene when none are named."""

AGAINST_SPECS = {"reference": "reference:mis-power", "mitsuba": "mitsuba:path"}


def _against(settings: Settings, scene: str, size: int, tested_skip: str = "") -> Case:
    """The second renderer of a two-sample comparison on ``scene``. It must render the tested
    renderer's geometry (given the same triangles where that one renders triangles) and measure
    pixels with its filter: a second renderer that cannot is refused, naming those that can. A
    scene the second renderer cannot express is a skip with its reason, and so is one the renderer
    under test does not render (``tested_skip``): nothing is rendered for a comparison that
    cannot be made."""
    case = _against_case(settings, scene, size)
    if not A.get(scene).closed_form:
        return case                      # (user scenes: _with_user_scenes refuses what cannot be compared)
    why = renderer_skip(scene, A.get(scene).scene(size, size), case.spec)
    if not why and tested_skip:
        why = f"nothing to compare: the renderer under test does not render this scene ({tested_skip})"
    return replace(case, skip=why) if why else case


def _against_case(settings: Settings, scene: str, size: int) -> Case:
    tested = settings.renderer
    pf = tested.pixel_filter if tested is not None else "box"
    other = RendererSpec.parse(AGAINST_SPECS.get(settings.against, "reference:mis-power"))
    segments = tested.adapter.triangles(tested) if tested is not None else None
    if segments is not None:
        meshed = other.adapter.on_triangles(other, segments)
        if meshed is None:
            can = [k for k, t in AGAINST_SPECS.items() if RendererSpec.parse(t).adapter.on_triangles(
                RendererSpec.parse(t), segments) is not None]
            raise FurnaceError(f"{tested.adapter.title} renders the scene's spheres and disks as triangles and "
                               f"{other.adapter.title} renders the exact shapes: compare it with "
                               f"{' or '.join('--against ' + k for k in can)}, which is given the same triangles")
        other = meshed
    if pf == "box":
        return Case(scene, other, (), size)
    if other.adapter.capabilities.pixel_filters != "any":
        can = [k for k, t in AGAINST_SPECS.items() if RendererSpec.parse(t).adapter.capabilities.pixel_filters == "any"]
        raise FurnaceError(f"{other.adapter.title} measures pixels with a box: it cannot be the second renderer of "
                           f"one with a {pf} filter (use {' or '.join('--against ' + k for k in can)}, which takes the "
                           "same filter)")
    return Case(scene, other.respec(other.text, pixel_filter=pf), (), size)


def _with_user_scenes(settings: Settings, catalogue: list, users: list, sz: int) -> Cases:
    """A run with user scenes (no closed form): the catalogue scenes as usual, and on each user
    scene the renderer under test (default: our mis-power) compared with the second renderer
    (``against``; our tracer when it is 'closed-form'). A user scene the second renderer cannot
    render is refused before anything runs, with the reason."""
    rest = build_cases(replace(settings, scenes=tuple(catalogue))) if catalogue else Cases([], [], [])
    if settings.renderer is not None:
        specs = [settings.renderer]
    else:                                          # our estimators (default: the three classic ones)
        specs = [RendererSpec.parse(f"reference:{v}") for v in settings.estimators or USER_SCENE_ESTIMATORS]
    cases, comparisons = list(rest.cases), list(rest.comparisons)
    for s in users:
        scene = A.get(s).scene(sz, sz)
        other = _against(settings, s, sz)
        why = renderer_skip(s, scene, other.spec) or skip_reason(other, scene)
        if why:
            raise FurnaceError(f"{s}: the second renderer ({other.spec.text}) cannot render it: {why}")
        for sp in specs:
            c = Case(s, sp, (), sz, skip=renderer_skip(s, scene, sp))
            if c.key == other.key:
                raise FurnaceError(f"{s}: the renderer under test is the second renderer ({sp.text}); compare it "
                                   "with another (--against mitsuba, or a --renderer)")
            cases.append(c)
            comparisons.append((c, other))
    return Cases(cases, list(rest.pairs), comparisons)


def default_checks(settings: Settings, scene: str, spec) -> tuple:
    """A catalogue case's checks: the adapter's, or the consistency check for an estimator
    declared consistent (by ``--consistent`` or by its adapter)."""
    if settings.consistent or spec.adapter.consistent(spec):
        return registry.CONSISTENT_CHECKS
    return spec.adapter.default_checks(scene, spec)


def _ours(scene: str, variant: str, size: int) -> Case:
    """A case of our tracer's ``variant`` with the checks its adapter runs by default (theory's)."""
    spec = RendererSpec.parse(f"reference:{variant}")
    return Case(scene, spec, spec.adapter.default_checks(scene, spec), size)


def build_cases(settings: Settings) -> Cases:
    """The cases, pairs and comparisons of a run.

    Without a renderer (or with ``reference:VARIANT``): the reference tracer's own suite
    (theory's checks included: variance, zero variance, variance ordering, convergence).
    With another renderer: its unbiasedness checks on every scene it can render, with the
    reasons it cannot render the others decided up front (:func:`renderer_skip`)."""
    check_names(settings)
    prof = PROFILES[settings.profile]
    sz = prof.size
    names = list(settings.scenes) if settings.scenes else A.names()
    users = [s for s in names if s.startswith(A.user.PREFIX)]
    if users:
        return _with_user_scenes(settings, [s for s in names if s not in users], users, sz)
    spec = settings.renderer
    if spec is not None:                          # one renderer (ours with a variant, or another) on every scene
        if settings.estimators and not spec.adapter.capabilities.theory:
            raise FurnaceError("--estimators applies to the reference tracer only; drop --renderer or --estimators")
        cases = [Case(s, spec, default_checks(settings, s, spec), sz,
                      skip=renderer_skip(s, A.get(s).scene(sz, sz), spec)) for s in names]
        comparisons = [(c, _against(settings, c.scene, sz, c.skip)) for c in cases] \
            if settings.against != "closed-form" else []
        return Cases(cases, [], comparisons)
    estimators = settings.estimators
    if estimators:
        cases = [_ours(s, v, sz) for s in names for v in estimators]
        comparisons = [(c, _against(settings, c.scene, sz)) for c in cases] \
            if settings.against != "closed-form" else []
        return Cases(cases, [], comparisons)
    plan = QUICK_PLAN if settings.profile == "quick" else _full_plan()
    cases = [_ours(s, v, sz) for s in names for v in plan.get(s, [])]
    pairs = []
    if "open-furnace-diffuse" in names:
        cases.append(Case("open-furnace-diffuse", "reference:uniform", ("convergence",), sz,
                          "open-furnace-diffuse / uniform (rate)"))
        pairs.append(Pair(Case("open-furnace-diffuse", "reference:brdf-rr-albedo", (), sz),
                          Case("open-furnace-diffuse", "reference:uniform-rr-albedo", (), sz)))
    if "sphere-light-plane" in names:
        lo = Case("sphere-light-plane", "reference:mis-balance?pixel=center", (), sz)
        for single in ("light?pixel=center", "brdf?pixel=center"):
            pairs.append(Pair(lo, Case("sphere-light-plane", f"reference:{single}", (), sz), "veach"))
        cases.append(Case("sphere-light-plane", "reference:mis-power", ("convergence",), sz,
                          "sphere-light-plane / mis-power (rate)"))
    return Cases(cases, pairs, [])
