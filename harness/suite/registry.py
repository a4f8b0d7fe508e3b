"""The checks a case can run, each declared once: its name, purpose, when it applies, what the
planner needs of it, its run function and its bias unit.

A case names its checks (``Case.checks``); the suite renders, plans and decides them from
these declarations: the planner reads :func:`holm_rows` (Holm's m), the spp floor and the
convergence levels; :func:`needs_finite_variance` tells applicability which cases need an
estimator with finite variance; the verdict calls each check's ``run``; the API offers the
checks that apply to any renderer (:func:`names` with ``theory=False``).

To add a check: a pure function in :mod:`harness.stats` returning a ``CheckResult`` (tested
on synthetic data that it passes when right and fails when wrong), and its :class:`Check` here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..batch import stack
from ..stats import checks
from .rows import CaseData, Row, skip_row

__all__ = ["Check", "CHECKS", "get", "names", "planned", "sample_checks_only", "holm_rows", "needs_finite_variance", "run_check", "LEVELS",
           "level_purpose", "level_spp", "LADDER", "CONSISTENT_CHECKS", "levels_of"]

LEVELS = (1, 2)
"""Convergence levels: level k renders the main batches' spp / 4^k."""

LADDER = (1, 2, 3)
"""The consistency check's rungs below the main batches (spp / 4, / 16, / 64): four rungs, 4x apart."""


def level_purpose(k: int) -> str:
    """The batches' purpose for convergence level k (part of their seeds' key)."""
    return f"level{k}"


def level_spp(spp: int, k: int) -> int:
    return max(1, spp // 4**k)


@dataclass(frozen=True)
class Check:
    """name
        as cases, the API and ``--checks`` name it.
    purpose
        what it decides, in a line.
    rows
        the names of the rows it writes (their ``CheckResult.name``).
    holm_rows
        how many statistical rows it adds to the run's Holm family at most (the plan's m).
    theory
        True: it applies only to an estimator furnace's theory knows (``Capabilities.theory``);
        False: to any renderer.
    finite_variance
        its test on batch means needs an estimator of finite variance.
    bias_unit
        the unit of its rows' bias ("relative" for the image mean, whose target is the run's
        target bias; "variance-ratio"; "slope"; None: no bias estimate).
    min_spp
        the plan's floor of spp per batch for it (the convergence levels divide the spp by 16).
    skew_floor
        the plan keeps the pixel means near-normal (enough spp per batch for skewed samples).
    levels
        the levels k it renders beside the main batches, each B batches at spp / 4^k (independent
        seeds: the level is part of their key).
    target_scale
        the plan aims at the target divided by this (the consistency check's limit is an
        extrapolation, its standard error ~1.5x the main batches' at a decay rate of 1/2).
    deterministic
        it decides without a p-value from any number of batches (exactness): a case with only
        such checks renders one batch.
    run
        (CaseData, Settings) -> its rows.
    skips
        (case) -> why it will not judge this case, known before anything renders ("" where it
        will): its run skips so, and the plan gives it no samples (:func:`planned`).
    """
    name: str
    purpose: str
    rows: tuple
    holm_rows: int
    theory: bool
    finite_variance: bool
    bias_unit: str | None
    run: Callable
    min_spp: int = 0
    skew_floor: bool = False
    levels: tuple = ()
    target_scale: float = 1.0
    deterministic: bool = False
    skips: Callable = lambda case: ""      # (judges every case)


def _filter_hint(res, st, ref):
    """A renderer judged as filtering with a box whose error sits next to region boundaries and
    not farther in: say so, and name the option (the hint shows where the row does not pass)."""
    h = checks.boundary_concentration(st.means, ref.value, ref.mask)
    if h is None or not h["concentrated"]:
        return res
    n, f = h["near"], h["far"]
    hint = (f"; the error sits next to region boundaries ({n['bias']:+.3g}, t = {n['t']:.1f} on the {n['pixels']} "
            f"pixels within {checks.BOUNDARY_REACH} of one; {f['bias']:+.3g}, t = {f['t']:.1f} on the {f['pixels']} "
            "farther in): what a pixel filter wider than the box gives -- declare the renderer's with "
            "--pixel-filter (e.g. gaussian:0.5, Mitsuba's default); a renderer that loses or adds energy where the "
            "radiance changes sharply (a clamp of bright contributions, a bias at edges or silhouettes) shows so too")
    return replace(res, message=res.message + hint, extra={**res.extra, "boundary": h})


def _unbiased_skips(case) -> str:
    cfg = case.spec.config()
    if cfg is not None and cfg.force_u is not None:
        return ("uniforms forced to an end of [0, 1) (force_u): the image's expectation is not the closed form; "
                "the sample checks judge it")
    return ""


def _unbiased(d: CaseData, settings) -> list:
    c, st, ref = d.case, d.st, d.ref
    alpha = settings.alpha
    why = _unbiased_skips(c)
    if why:
        return [skip_row(c.name, "image-mean", why, alpha)]
    res = checks.global_mean_test(st.means, ref.value, ref.mask, alpha, tolerance=settings.tolerance,
                                  independent_pixels=c.independent_pixels, spread_batches=d.spread_batches)
    if st.precision:                 # images in float32 (or half): what their format can represent
        res = replace(res, extra={**res.extra, "format_floor": checks.FORMAT_FLOOR_ROUNDOFFS * st.precision})
    # a renderer whose filter is declared may have another one: say so where its error sits at the boundaries
    if c.spec.adapter.capabilities.pixel_filters == "any" and c.spec.pixel_filter == "box" and ref.measurement == "box":
        res = _filter_hint(res, st, ref)
    return [Row(c.name, res)]


def pixel_skew_problem(st, pilot) -> str:
    """Why per-pixel t tests on these batches would not be calibrated ("" if they would): the
    per-sample skewness from the pilot's third moments, or without them the pooled skewness of
    standardised batch means of the main batches scaled to one sample, against the samples behind
    each pixel mean (:func:`checks.pixel_skew_ok`)."""
    skew = pilot.skewness if pilot is not None and pilot.skewness is not None else \
        st.batch_mean_skewness() * math.sqrt(st.spp)
    ok, why = checks.pixel_skew_ok(skew, st.n * st.spp)
    return "" if ok else why


def _pixels(d: CaseData, settings) -> list:
    c, st, ref, pilot = d.case, d.st, d.ref, d.pilot
    alpha = settings.alpha
    if pilot is None:
        return [skip_row(c.name, "pixels", "no pilot", alpha)]
    if c.spec.pixel_filter != "box":
        return [skip_row(c.name, "pixels", f"a {c.spec.pixel_filter} pixel filter spreads each sample over "
                                           "neighbouring pixels: the per-pixel tests need independent pixels", alpha)]
    if not c.independent_pixels:
        return [skip_row(c.name, "pixels", "the renderer does not guarantee independent pixels "
                                           "(--independent-pixels to combine pixel tests)", alpha)]
    why = pixel_skew_problem(st, pilot)
    if why:
        return [skip_row(c.name, "pixels", why, alpha)]
    testable = checks.testable_pixels(pilot.means, ref.value, ref.mask, pilot.variances, st.spp)
    chi, mz = checks.pixel_tests(st.means, ref.value, ref.mask, alpha, testable=testable)
    return [Row(c.name, chi), Row(c.name, mz)]


def _variance(d: CaseData, settings) -> list:
    c, st, ref = d.case, d.st, d.ref
    alpha = settings.alpha
    sig = d.entry.variance(c.variant, d.scene, ref.measurement)
    if st.variances is None:
        return [skip_row(c.name, "variance", "renderer reports no per-sample moments", alpha)]
    if not np.any(sig[ref.mask] > 0):
        return [Row(c.name, checks.zero_variance(st.means, st.variances, ref.value, ref.mask))]
    return [Row(c.name, checks.variance_test(st.variances, sig, ref.mask, alpha))]


def _zero_variance(d: CaseData, settings) -> list:
    st, ref = d.st, d.ref
    return [Row(d.case.name, checks.zero_variance(st.means, st.variances, ref.value, ref.mask))]


def _levels(d: CaseData, ks) -> list | None:
    """[(spp, batch means)] of the levels ``ks`` (the main batches' count each) and the main
    batches, in increasing spp; None if a level's batches are missing."""
    c, st = d.case, d.st
    out = []
    for lv in sorted(ks, reverse=True):
        got = [d.batches.get((c.key, level_purpose(lv), i)) for i in range(st.n)]
        if any(b is None for b in got):
            return None
        s = stack(got)
        out.append((s.spp, s.means))
    return out + [(st.spp, st.means)]


def _convergence(d: CaseData, settings) -> list:
    c, ref = d.case, d.ref
    levels = _levels(d, LEVELS)
    if levels is None:
        return [skip_row(c.name, "convergence", "missing level batches", settings.alpha)]
    return [Row(c.name, checks.convergence_rate(levels, ref.value, ref.mask, settings.alpha))]


def _consistency(d: CaseData, settings) -> list:
    c, ref = d.case, d.ref
    levels = _levels(d, LADDER)
    if levels is None:
        return [skip_row(c.name, "consistency", "missing rung batches", settings.alpha)]
    res = checks.consistency_test(levels, ref.value, ref.mask, settings.alpha,
                                  target=settings.tolerance or settings.target_bias)
    if d.st.precision:               # images in float32 (or half): what their format can represent
        res = replace(res, extra={**res.extra, "format_floor": checks.FORMAT_FLOOR_ROUNDOFFS * d.st.precision})
    return [Row(c.name, res)]


CHECKS = {c.name: c for c in (
    Check("unbiased", "the image mean matches the closed form (one t test across batches)", ("image-mean",), 1,
          theory=False, finite_variance=True, bias_unit="relative", run=_unbiased, skips=_unbiased_skips),
    Check("pixels", "each pixel matches the closed form (chi-square of z scores, largest |z| with Sidak)",
          ("pixels-chi2", "pixels-max-z"), 2, theory=False, finite_variance=True, bias_unit=None, run=_pixels,
          skew_floor=True),
    Check("convergence", "the error falls as N^-1/2 (the slope of log error against log spp)", ("convergence",), 1,
          theory=False, finite_variance=True, bias_unit="slope", run=_convergence, min_spp=64, levels=LEVELS),
    Check("consistency", "a consistent estimator's bias vanishes as N grows (a ladder of N, 4x apart, fit by "
                         "c0 + c1 N^-a: UNBIASED, CONSISTENT, INCONSISTENT)", ("consistency",), 1, theory=False,
          finite_variance=True, bias_unit="relative-limit", run=_consistency, min_spp=256, levels=LADDER,
          target_scale=1.5),
    Check("variance", "the per-sample variance matches theory's closed form", ("variance",), 1, theory=True,
          finite_variance=True, bias_unit="variance-ratio", run=_variance),
    Check("zero-variance", "an estimator theory says is exact renders the closed form in every sample",
          ("zero-variance",), 0, theory=True, finite_variance=False, bias_unit=None, run=_zero_variance,
          deterministic=True),
)}
"""Every check by name, in the order the API lists them."""


CONSISTENT_CHECKS = ("consistency",)
"""The checks of an estimator declared consistent (its bias at one N is expected): the bias ladder
replaces the image-mean and per-pixel tests, which would fail it at every finite N."""


def levels_of(case_checks) -> tuple:
    """The levels a case's checks render beside its main batches."""
    return tuple(sorted({k for n in case_checks for k in get(n).levels}))


def target_scale(case_checks) -> float:
    return max([get(n).target_scale for n in case_checks] + [1.0])


def get(name: str) -> Check:
    try:
        return CHECKS[name]
    except KeyError:
        raise ValueError(f"unknown check {name!r}") from None


def names(*, theory: bool) -> tuple:
    """The checks that apply to a renderer (with ``theory``: an estimator theory knows too)."""
    return tuple(n for n, c in CHECKS.items() if theory or not c.theory)


def planned(case) -> tuple:
    """The case's checks that need samples planned for them: neither deterministic nor skipped
    before rendering (:attr:`Check.skips`)."""
    return tuple(n for n in case.checks if not get(n).deterministic and not get(n).skips(case))


def sample_checks_only(case) -> bool:
    """Whether every check of a case skips it before rendering (or decides without a p-value):
    the plan gives it the profile's fewest samples and the first look does not re-plan it."""
    return bool(case.checks) and not planned(case)


def holm_rows(case_checks) -> int:
    """The statistical rows a case's checks add to Holm's family at most."""
    return sum(get(n).holm_rows for n in case_checks)


def needs_finite_variance(case_checks) -> bool:
    return any(get(n).finite_variance for n in case_checks)


def run_check(name: str, d: CaseData, settings) -> list:
    return get(name).run(d, settings)
