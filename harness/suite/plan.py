"""Sample-size planning: from a pilot to each case's number of batches and spp.

A bias test reaches its promise when its detectable bias, recomputed from the
*final* data at Holm's strictest threshold a = alpha / m with 99% power,

    det = (t_{1-a/2, B-1} + t_{0.99, B-1}) s / sqrt(B),

is within the target delta (s: standard deviation of the B per-batch errors).
The fewest samples any test could use for that promise are a z test's with
known variance, n* = ((z_{1-a/2} + z_{0.99}) sigma / delta)^2. The plan aims
near it in three ways:

* the per-sample variance sigma^2 of the tested statistic comes from the
  pilot's per-sample moments where the renderer reports them (many degrees of
  freedom; the channels combined with their correlation over the pilot's
  batches), guarded by the pilot's batch means (a heavy tail that the moments
  of a few samples miss shows there), from each pixel's spread for a renderer
  that reports images only and declares its pixels independent, and for one
  that does not: where precision rounds follow, from each pixel's spread too,
  guarded by the image means' 90% lower bound (MEANS_LCB), its planned batches
  sized for the 3% lower quantile of their own spread (FIRST_STAGE_QUANTILE)
  and the rounds capped at what the image means' 90% upper bound would plan;
  that bound (n - 1) s^2 / chi2_{0.10, n-1} where none follow (MEANS_UCB);
* at the first look the batch count is planned again, at the same spp, from the
  main batches' per-sample variance (:func:`look_variance`: their moments where
  the renderer reports them, guarded by each pixel's spread; else each pixel's
  spread, :func:`spread_variance`; never the image mean's own), which has many
  more degrees of freedom than the pilot's;
* the plan aims det at delta for the *expected* final spread, s^2 = sigma^2 /
  spp, with no margin (a spread pooled over independent pixels, whose
  hundreds of dof make a margin cheap: its 90% upper quantile,
  POOLED_QUANTILE): after its last batch, a case whose final spread is
  wider renders more batches until det <= delta (:func:`batches_to_reach`,
  up to EXTEND_MAX times the plan). That rule reads the spread of the batch
  means, never their mean, so the test's level is kept (a two-stage sample
  size in the manner of Stein's; measured in tests/harness/suite/test_promise.py
  and benchmarks/calibrate_verdicts.py). With a tolerance the stopping rule
  would read the bias too, so there the plan keeps a margin instead: det <=
  delta at the 99% upper quantile of s^2 (chi2_{0.99, B-1} / (B - 1));
* batches and spp are chosen together: more batches buy t degrees of freedom
  at the threshold (t_{1-a/2, 11} is 1.5x t_{1-a/2, 47} at a = 1e-4; at 64
  batches the t quantiles cost 1.12x n*), each render call costs an overhead,
  where the renderer's pixels are independent the bias test pools its spread
  over them (:func:`checks.pooled_spread`: (B - 1) x :func:`pixel_dof`
  degrees of freedom, hundreds per batch), so its t quantiles are nearly the
  z test's at any batch count and the fewest batches cost no samples,
  and the plan of least predicted cost among the profile's batch counts wins.
  For another renderer the overhead is measured in the pilot (a timing batch
  at 4x the pilot's spp beside the pilot's own, and where the plan from them
  takes at least 4x that spp two more at half the plan's spp, the case planned
  again from the faster: the cost of a sample, which 8 and 32 spp at 12 x 12
  pixels do not resolve; a resumed run reads the same stored seconds and
  plans the same, a fresh repeat may not); our tracer's
  plan counts samples only (a call costs it 1.5-3 ms at 12 x 12 pixels, 12-34
  samples per pixel's worth, yet the quick suite took 38.5 s counting samples
  only against 38.9 s with that overhead counted: the long cases dominate), so
  that a seed gives the same plan, batches and verdict on every run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..stats import checks
from ..stats import distributions as D
from ..stats.distributions import norm_isf
from ..stats.power import t_isf
from . import registry
from .registry import LEVELS, level_purpose, level_spp

__all__ = ["Plan", "pilot_variance", "plan_case", "render_cost", "expected_rows", "batches_to_reach", "LEVELS",
           "level_purpose", "level_spp", "TIMING_FACTOR", "RETIME_FACTOR", "EXTEND_MAX", "LOOK_FRACTIONS", "PIXEL_FLOOR_MAX",
           "obf_spending", "look_batches", "needed_spp", "fit_budget", "budget_groups", "spread_variance",
           "replan_batches", "look_variance", "LOOK_GUARD", "MEANS_UCB", "MEANS_LCB", "FIRST_STAGE_QUANTILE", "pixel_dof",
           "POOLED_QUANTILE", "chi2_ratio"]

TIMING_FACTOR = 4
"""The timing batch renders this many times the pilot's spp."""
RETIME_FACTOR = 4
"""A plan whose spp is this many times the first timing batch's (or more) is timed again: two
batches at half its spp, the faster read (:func:`render_cost`; the first render at a size may
pay for memory it touches for the first time: 20 against 13 ms for our tracer in-process at 584
spp)."""

EXTEND_MAX = 4
"""A case whose final spread is wider than its plan's renders more batches, up to this many
times its plan's (:func:`batches_to_reach`)."""

PIXEL_FLOOR_MAX = 8
"""The per-pixel tests' calibration needs near-normal pixel means (:func:`checks.pixel_skew_ok`);
for heavy-tailed samples that can be hundreds of times what the image-mean test needs (a
closed furnace under MIS: 1585 spp per batch against the profile's 8). A plan grants it up to this many times the case's other need;
beyond, the per-pixel tests are skipped with the samples they would need (they cannot be
calibrated with fewer), and the plan says so."""

LOOK_FRACTIONS = (0.25, 0.5, 1.0)
"""The main batches render in stages; after each but the last, an interim look stops the cases
that have failed (with a tolerance, also those shown within it)."""


def obf_spending(a: float, fractions=LOOK_FRACTIONS) -> list:
    """Alpha spent at each look: increments of the O'Brien-Fleming-type spending function
    alpha(t) = 2 - 2 Phi(z_{1-a/2} / sqrt(t)) (Lan & DeMets 1983), alpha(1) = a. Each increment is
    used as its look's own level (Bonferroni over the looks, valid whatever their correlation),
    so the family-wise rate over all looks stays at a. Early looks spend almost nothing
    (a = 0.005: 2e-8 at a quarter of the batches, 7e-5 at half): they stop only clear failures,
    and the last look keeps nearly all of a."""
    from ..stats.distributions import norm_isf, norm_sf
    z = norm_isf(a / 2)
    spent = [min(a, 2.0 * float(norm_sf(z / math.sqrt(t)))) for t in fractions]
    spent[-1] = a
    return [spent[0]] + [max(0.0, spent[k] - spent[k - 1]) for k in range(1, len(spent))]


def look_batches(B: int, fractions=LOOK_FRACTIONS) -> list:
    """Batches at each look for B planned batches (at least 8 at an interim look: the
    normality guard and the t test need a few; never more than B)."""
    out = []
    for t in fractions:
        n = B if t >= 1 else min(B, max(8, int(math.ceil(B * t))))
        if not out or n > out[-1]:
            out.append(n)
    return out

POWER = 0.99


@lru_cache(maxsize=1024)
def chi2_isf(q: float, dof: int) -> float:
    """chi2's upper quantile, cached (the planner asks for the same few degrees of freedom)."""
    return float(D.chi2_isf(q, dof))


@lru_cache(maxsize=1024)
def chi2_ppf(q: float, dof: int) -> float:
    return float(D.chi2_ppf(q, dof))


MEANS_UCB = 0.10
"""A renderer that reports images only, and whose pixels are not independent (a filter that
correlates them), has only its pilot's image means to plan from. Their 90% upper confidence bound
(n - 1) s^2 / chi2_{0.10, n-1} (eight pilot batches: 2.5x the estimate on average) plans it where
no precision rounds follow (a tolerance, the consistency ladder, a fixed spp); elsewhere it sets
the precision rounds' cap, EXTEND_MAX x the samples this bound's plan would render
(:attr:`Plan.extend`), and the seconds a ``--budget`` fits (:attr:`Plan.room_seconds`: its
clock may cut the rounds, so it keeps the bound plan's room for them). Where its pixels are
independent it is planned from each pixel's spread (:func:`spread_variance`, P (n - 1) degrees
of freedom), as the first look re-plans: Mitsuba's samples per verdict fell from 2.99x to 1.41x n* (median, ``furnace
validate``, 20 seeds: docs/calibration.md; 1.13x since the bias test pools its spread over the
pixels). That plan was once taken back: at the 4-spp floor a clamped LuxCore's batch means were
far from normal at the first look, where its per-pixel tests failed and stopped it with its -89%
image-mean bias INCONCLUSIVE. Such a row now keeps its case running (``_stops`` in run.py), and
images-only renderers keep 8 spp per batch (``Profile.floor_spp``)."""

MEANS_LCB = 0.10
"""Where precision rounds follow, the undeclared images-only renderer of MEANS_UCB is planned from
each pixel's spread over its pilot as well (:func:`spread_variance`: P (n - 1) degrees of freedom
where its pixels happen to be independent), guarded by its image means' 90% lower confidence
bound (n - 1) s^2 / chi2_{0.90, n-1} (0.58x their estimate at eight batches): where a filter
correlates the pixels, or a tail shows in the image means only, that bound lies above the
pixels' sum and sets the plan. Which pixels are independent changes no verdict here: the plan
reads the pilot, which the test never does, and the test after the round divides by the planned
batches' spread on their dof (Stein's two-stage test, ``run.batches_needed``), which keeps its
level whatever the plan (0.99 +- 0.035 x nominal at 1e-3, docs/calibration.md). Before
(MEANS_QUANTILE, 2026-12-24 to 12-25): the image means alone, read low at chi2_{0.85, 7}, whose
seven degrees of freedom left a plan whose first batches already reached the target with
samples to spare in a fifth of the runs (41 of 200 image-mean rows; 17 now): samples per
verdict 1.25x n* at the median, 1.51x at the 90th percentile (``python:``, 100 seeds; now 1.20x
and 1.27x; docs/calibration.md)."""

FIRST_STAGE_QUANTILE = 0.03
"""The planned batches of a plan read through MEANS_LCB are sized for the 3% lower quantile of
their spread, chi2_{0.03, B-1} / (B - 1) (0.50x at 24 batches), rather than its expectation.
Stein's round, sized from that spread alone, then adds what the target needs in about 97% of
the runs, and a run's samples are its t quantiles' share over n*, (t_{B0-1} quantiles / z)^2
(1.24x at 24 batches at Holm's threshold of three cases, a rounding of its batch count on top).
The other runs end at their planned batches with samples to spare, which no round gives back:
in ``furnace validate`` of a ``python:`` renderer (100 seeds) 10 of its 200 image-mean rows ended
above 1.3x n* (at most 2.05x), against 34 (at most 4.27x) with the rule before (see MEANS_LCB);
sized for the 10% quantile, 19 rows did (at most 3.1x; an experiment whose batch count was
chosen by its first stage's seconds). The batch count is chosen by the seconds
of the whole case, the round's expected batches included (:func:`_plan`), and the plan's
predicted seconds count them. The price is batches where each call costs a start-up (1.71x the
seconds of a first stage at the median spread, simulated, against 1.59x for the rule before:
tests/harness/suite/test_promise.py); where samples are the cost it saves (0.93x)."""


@dataclass(frozen=True)
class Plan:
    """``batches`` x ``spp`` for one case; ``capped``: the profile's limits stopped it short of
    the plan that reaches the target; ``variance``: the per-sample variance planned with;
    ``seconds``: the predicted render time."""
    batches: int
    spp: int
    capped: bool
    variance: float
    seconds: float
    set_by: str = "image-mean"
    """What set the spp: "image-mean" (the bias test's need), "<check> minimum" (a check's floor
    of samples per batch), "pixel skew floor" (near-normal pixel means for the per-pixel tests),
    "profile cap" (the profile's most spp per batch), "fixed spp", "tied" (a compared pair), or
    "exact: one batch" (theory's exact estimators: only deterministic checks; "exact: two batches"
    where the case is a side of a two-sample comparison), "sample checks only"
    (every other check skips the case before it renders)."""
    limit_spp: float = math.nan
    """The information limit of the image-mean test, in samples per pixel over all batches: a z
    test's with known variance, n* = ((z_{1-a/2} + z_{0.99}) sigma / target)^2."""
    pixel_spp: int = 0
    """Where the per-pixel tests' skew floor was not granted (more than PIXEL_FLOOR_MAX x the
    case's other need): the spp per batch they would need; they are skipped, saying so."""
    extend: float = EXTEND_MAX
    """The precision rounds render at most this many times ``batches`` (:attr:`most_batches`):
    EXTEND_MAX, or for an undeclared images-only plan (:attr:`first_stage_quantile`) EXTEND_MAX x the
    samples the means' 90% bound would have planned, in batches at this plan's spp (about
    2.5 / 0.50 = 5 x EXTEND_MAX at eight pilot batches where both plans choose 24 batches and
    the pixels' spread reads the means' estimate: the bound is 2.5x it on average, the first stage
    its 3% quantile; EXTEND_MAX where both are at the profile's cap), so that the rounds' cap is
    the bound's."""

    room_seconds: float | None = None
    """For an undeclared images-only plan (:attr:`first_stage_quantile`): the predicted seconds of the
    plan their 90% bound would have made, which a ``--budget`` fits in its place (the room for the
    precision rounds that catch a pilot that under-read the variance, as the bound's own plan would
    have had it)."""

    first_stage_quantile: float | None = None
    """For a plan of a renderer that reports images only, undeclared, where precision rounds follow:
    the lower quantile of its planned batches' spread they were sized for (FIRST_STAGE_QUANTILE),
    its variance read from each pixel's spread guarded by the image means (MEANS_LCB); else None."""

    expected_batches: int | None = None
    """For such a plan: the batches Stein's round is expected to take it to, at the expected spread
    (its :attr:`seconds` count them); else None."""

    @property
    def most_batches(self) -> int:
        return int(math.ceil(self.extend * self.batches - 1e-9))


def expected_rows(cases, pairs, comparisons) -> int:
    """An upper bound of the statistical rows of a run (Holm's m): the plan's threshold."""
    return max(1, sum(registry.holm_rows(c.checks) for c in cases) + len(pairs) + 2 * len(comparisons))


def _weights(ref) -> np.ndarray:
    """a (3,): the image-mean statistic is sum_c a_c X_c plus a constant, X_c the masked image
    total of channel c (:func:`checks.channel_weights`)."""
    return checks.channel_weights(ref.value, ref.mask)[0]


def _channel_correlation(st, ref) -> np.ndarray:
    """(3, 3): the correlation of the channels of a sample, pooled over the masked pixels from each
    pixel's covariance over the batches (1 where a channel has no spread: the bound)."""
    x = st.means[:, ref.mask, :]                             # (B, P, 3)
    d = x - x.mean(axis=0)
    c = np.einsum("bpi,bpj->ij", d, d)
    sd = np.sqrt(np.diag(c))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = c / np.outer(sd, sd)
    return np.clip(np.where(np.outer(sd, sd) > 0, rho, 1.0), -1.0, 1.0)


def _combined(v, rho, ref) -> float:
    """Per-sample variance of the image-mean statistic from ``v`` (3,), each channel's per-sample
    variance of the masked image total, and ``rho``, the channels' correlation: a^T S a. The
    channels of a sample come from the same path; summing their variances as if independent had
    underestimated plans up to 3x, and the Cauchy-Schwarz bound (every rho 1) overestimates
    wherever the channels are not fully correlated (1.6x for independent channels of variances
    1, 2 and 3; the catalogue's scenes are mostly grey, where both agree)."""
    a = _weights(ref)
    sd = np.sqrt(v)
    return float(max(0.0, (a * sd) @ rho @ (a * sd)))


def _spread_lcb(g, spp: int, q: float = 0.01) -> float:
    """The 1 - q lower confidence bound (99% by default) of the per-sample variance from per-batch
    statistics ``g`` at ``spp``: the guard of the pilot and of the re-plan (a heavy tail, or pixels a
    filter correlates, show in the batch means' spread)."""
    n = len(g)
    return float(np.var(g, ddof=1) * spp) * (n - 1) / float(chi2_isf(q, n - 1)) if n > 1 else 0.0


def pilot_variance(pilot, ref, independent_pixels: bool = False, quantile: float | None = 0.5) -> float:
    """Per-sample variance of the image-mean statistic for planning (see the module): from the
    moments (channels combined with their correlation), guarded by the image mean's 99% lower
    bound; for a renderer that reports images only, from its pixels' spread where they are
    independent (:func:`spread_variance`); else with ``quantile`` None (precision rounds follow)
    from its pixels' spread too, guarded by the image means' MEANS_LCB lower bound, and with a
    ``quantile`` from the image means alone, (n - 1) s^2 / chi2_{quantile, n-1}: their 90% upper
    bound (MEANS_UCB) where no rounds follow, their median-unbiased variance by default
    (``furnace bench``'s prediction of a verdict's cost)."""
    g, _, _ = checks.per_batch_relative(pilot.means, ref.value, ref.mask)
    n = len(g)
    var_means = float(np.var(g, ddof=1) * pilot.spp) if n > 1 else math.inf
    if pilot.variances is None:
        if independent_pixels or quantile is None:
            return spread_variance(pilot, ref, 0.01 if independent_pixels else MEANS_LCB)
        return var_means * (n - 1) / float(chi2_ppf(quantile, n - 1)) if n > 1 else math.inf
    # the batch means' 99% lower confidence bound: above the moments' estimate only for a heavy tail
    return max(_moments_variance(pilot, ref), _spread_lcb(g, pilot.spp))


def _moments_variance(st, ref) -> float:
    """Per-sample variance of the image-mean statistic from a stack's moments: each channel's
    variance of the masked image total (the batches' mean of each pixel's), combined with the
    channels' correlation (:func:`_combined`)."""
    rho = _channel_correlation(st, ref) if st.means.shape[0] > 1 else np.ones((3, 3))
    return _combined(st.variances[:, ref.mask, :].mean(0).sum(0), rho, ref)


def spread_variance(st, ref, guard: float = 0.01) -> float:
    """Per-sample variance of the image-mean statistic from a case's first main batches, for the
    re-plan at the first look of a renderer without moments (``_Run.replan`` in run.py,
    :func:`look_variance`), from each pixel's spread over the batches, P (B - 1) degrees of
    freedom: the statistic is sum_p y_p with y_p = sum_c a_c x_pc (:func:`_weights`), so for
    independent pixels its variance is sum_p Var(y_p), the channels' correlation included. For
    normal samples each pixel's spread is independent of every mean, so a batch count chosen from
    it leaves the t test's level (the image mean's own spread, B - 1 dof, would not: stopping
    where it happens to be small makes the test liberal, 1.2-1.4x its level in a simulation of
    that rule). Where the bias test pools its spread over the pixels (:func:`checks.pooled_spread`)
    this is the spread it divides by, but with P (B - 1) degrees of freedom it hardly varies
    (1/sqrt(P) of the image mean's relative scatter), so choosing by it does not move the level
    measurably where many pixels carry the variance (tests/harness/suite/test_promise.py,
    benchmarks/calibrate_verdicts.py); where few do, it may (2 x 2 pixels, a = 0.05: 5.8% over
    1000 simulated runs, 4.6% re-planned from moments). Guarded, as the pilot is, by the 99% lower
    confidence bound of the image means' spread (a heavy tail, or pixels a filter correlates, show
    there; ``guard``: 1 - the bound's confidence, MEANS_LCB for an undeclared pilot)."""
    g, _, _ = checks.per_batch_relative(st.means, ref.value, ref.mask)
    n = len(g)
    if n < 2:
        return math.inf
    pixels = float(_pixel_variances(st, ref).sum() * st.spp)
    return max(pixels, _spread_lcb(g, st.spp, guard))


LOOK_GUARD = 0.01
"""The first look of a renderer with moments reads its variance from them, guarded by the
1 - LOOK_GUARD lower confidence bounds of each pixel's spread and of the image means'
(:func:`look_variance`)."""


def look_variance(st, ref) -> tuple[float, bool]:
    """(per-sample variance of the image-mean statistic, whether it is read from moments) for the
    re-plan at the first look (``_Run.replan``), from a case's first main batches. Without moments,
    each pixel's spread (:func:`spread_variance`: P (B - 1) degrees of freedom, at the look's few
    batches a scatter the re-plan's margin must cover). With moments, from them: each pixel's
    thousands of samples, not its B - 1 batch means, so the estimate hardly scatters and the
    re-plan's margin is the final spread's alone (:func:`replan_batches`). Read from the spread, the
    quick suite's first looks scattered the batch counts of the cases where few pixels carry the
    variance (sphere-light-plane / light: 10-15 effective pixels, 16 batches) by about 10%, so a
    sixth of those rows ended at more than 1.3x the information limit. For normal samples a
    batch's variance is independent of its mean, as a pixel's spread over the batches is, so the
    choice does not read the mean. Guarded by the LOOK_GUARD lower confidence bounds of the pixels'
    spread (on their Welch-Satterthwaite dof, :func:`pixel_dof`) and of the image means': a renderer
    whose moments understate the spread of its batch means (samples correlated within a batch)
    shows there."""
    if st.variances is None or st.means.shape[0] < 2:
        return spread_variance(st, ref), False
    g, _, _ = checks.per_batch_relative(st.means, ref.value, ref.mask)
    nu = float(max(1, math.floor((st.means.shape[0] - 1) * pixel_dof(st, ref))))   # (whole: cached quantiles)
    pixels = float(_pixel_variances(st, ref).sum() * st.spp) / chi2_ratio(LOOK_GUARD, nu)
    return max(_moments_variance(st, ref), pixels, _spread_lcb(g, st.spp, LOOK_GUARD)), True


def _pixel_variances(st, ref) -> np.ndarray:
    """(P,): each masked pixel's variance over the stack's batches of its share of the image-mean
    statistic, y_p = sum_c a_c x_pc (:func:`_weights`)."""
    return np.var(st.means[:, ref.mask, :] @ _weights(ref), axis=0, ddof=1)


def render_cost(pilot, timing, pixels: int) -> tuple[float, float]:
    """(seconds per render call, seconds per sample) from the pilot (median) and the timing batch
    (of several, the fastest of those of most spp: the first at TIMING_FACTOR x the pilot's spp,
    two more at half the plan's where that is far above it, ``_Run.pilot_and_plan``); without a
    timing batch, a cost in samples: (0, 1)."""
    if timing is None:
        return 0.0, 1.0
    if isinstance(timing, (list, tuple)):
        most = max(b.spp for b in timing)
        timing = min((b for b in timing if b.spp == most), key=lambda b: float(b.seconds))
    t1 = float(np.median(pilot.seconds))
    t4, s1, s4 = float(timing.seconds), pilot.spp * pixels, timing.spp * pixels
    per_sample = max((t4 - t1) / (s4 - s1), 0.0) if s4 > s1 else t1 / s1
    return max(t1 - per_sample * s1, 0.0), per_sample


def _dof(B: int, per_batch: float) -> float:
    """The bias test's degrees of freedom at B batches: B - 1, or (B - 1) x ``per_batch`` where its
    spread is pooled over independent pixels (:func:`pixel_dof`), rounded so the t quantiles'
    caches see few values."""
    return float(B - 1) if per_batch <= 1.0 else round((B - 1) * per_batch, 1)


def pixel_dof(st, ref) -> float:
    """The degrees of freedom per batch of the image-mean test's pooled spread
    (:func:`checks.pooled_spread`), from a stack's pixels: Welch-Satterthwaite's (sum_p v_p)^2 /
    sum_p v_p^2, the effective count of pixels that carry the variance, with sum_p v_p^2 estimated
    without its noise's upward bias (E[s^4] = v^2 (n + 1) / (n - 1) for n normal batches); at
    least 1 and at most the number of pixels (one pixel: the image mean's own B - 1)."""
    n = st.means.shape[0]
    if n < 2:
        return 1.0
    v = _pixel_variances(st, ref)
    q = float((v * v).sum()) * (n - 1) / (n + 1)
    return max(1.0, min(float(v.size), float(v.sum()) ** 2 / q)) if q > 0 and math.isfinite(q) else 1.0


POOLED_QUANTILE = 0.10
"""A bias test whose spread is pooled over independent pixels is planned for the 90% upper
quantile of its final spread, chi2_{0.90, dof} / dof (1.09x the samples at 400 dof), not its
expectation: at the expectation half its cases end a hair above the target and need precision
rounds, and a case whose batch means are far from normal gets none (``_Run.precision_rounds``),
so it stays INCONCLUSIVE (schlick-furnace / mis-power, quick suite seed 14: detectable 1.005x
the target). With B - 1 dof that margin would cost 1.3x at 24 batches; pooled it is cheap."""


def chi2_ratio(q: float, dof: float) -> float:
    """chi2_{1-q, dof} / dof, the upper q quantile of s^2 / sigma^2 on ``dof``: exact (cached) up to
    200 dof, above it Wilson-Hilferty's cube (1 - c + z_q sqrt(c))^3, c = 2 / (9 dof), within 6e-5
    of the exact quantile from 150 dof on. (The exact one costs ~40 ms at 1000 dof, and a pooled
    spread has thousands, a new value for each case and batch count.)"""
    if dof <= 200:
        return float(chi2_isf(q, dof)) / dof
    c = 2.0 / (9.0 * dof)
    return (1.0 - c + float(norm_isf(q)) * math.sqrt(c)) ** 3


def _quantile(dof: float, margin: bool, per_batch: float, low: float | None = None) -> float:
    """The planned final s^2 / sigma^2: its 99% upper quantile with ``margin``, its POOLED_QUANTILE
    upper quantile for a pooled spread, its ``low`` lower quantile where given (a first stage that
    Stein's round completes: FIRST_STAGE_QUANTILE), else 1 (the expectation)."""
    if margin:
        return chi2_ratio(0.01, dof)
    if per_batch > 1.0:
        return chi2_ratio(POOLED_QUANTILE, dof)
    return float(chi2_ppf(low, int(dof))) / dof if low is not None else 1.0


def _factor(B: int, a: float, margin: bool = False, per_batch: float = 1.0, low: float | None = None) -> float:
    """k^2 x q for B batches at threshold a: k = t_{1-a/2, dof} + t_{power, dof} (the detectable
    bias per standard error) and q the planned quantile of the final s^2 / sigma^2
    (:func:`_quantile`); dof = B - 1, or (B - 1) ``per_batch`` for a spread pooled over
    independent pixels (:func:`_dof`)."""
    dof = _dof(B, per_batch)
    k = _k(a, dof)
    return k * k * _quantile(dof, margin, per_batch, low)


def _k(a: float, dof: float) -> float:
    """t_{1-a/2, dof} + t_{POWER, dof}: the detectable bias per standard error at threshold ``a``."""
    return t_isf(a / 2, dof) + t_isf(1 - POWER, dof)


def _first(reached, lo: int, hi: int) -> int:
    """The first i in [lo, hi) with ``reached(i)`` true, for a condition that stays true once it is
    (hi if none): a bisection, a few evaluations instead of one per i."""
    while lo < hi:
        mid = (lo + hi) // 2
        if reached(mid):
            hi = mid
        else:
            lo = mid + 1
    return lo


def needed_spp(var: float, B: int, a: float, target: float, margin: bool = False, per_batch: float = 1.0,
               low: float | None = None) -> float:
    """Samples per pixel per batch at which B batches of a statistic with per-sample variance
    ``var`` reach ``target`` at threshold ``a`` with 99% power, for the expected final spread (its
    99% upper quantile with ``margin``, its POOLED_QUANTILE one for a pooled spread, its ``low``
    lower quantile for a first stage: :func:`_quantile`): the plan's rule; ``furnace bench``
    predicts a verdict's cost with it too. ``per_batch``: the test's degrees of freedom per batch
    (:func:`_dof`)."""
    return var * _factor(B, a, margin, per_batch, low) / (B * target * target) if math.isfinite(var) else math.inf


def batches_to_reach(sd: float, B: int, a: float, target: float, most: int, per_batch: float = 1.0,
                     dof: float | None = None, quantiles: float | None = None) -> int | None:
    """The fewest batches, at least B, with which a per-batch spread ``sd`` gives a detectable bias
    within ``target`` at threshold ``a`` (99% power); None if more than ``most`` would be needed.
    ``per_batch``: the test's degrees of freedom per batch (:func:`_dof`); ``dof``: the test's
    degrees of freedom whatever the batch count (a spread read from the first batches only:
    Stein's two-stage test); ``quantiles``: the sum of the test's two quantiles whatever the
    batch count, in place of t's (a Behrens-Fisher test on each side's first batches)."""
    if not (math.isfinite(sd) and sd > 0):
        return B if sd == 0 else None
    steps, n = [], max(B, 2)
    while n <= most:                       # the batch counts tried: steps of n // 32 (at least 1)
        steps.append(n)
        n += max(1, n // 32)

    def reached(n: int) -> bool:
        if quantiles is not None:
            return quantiles * sd / math.sqrt(n) <= target
        nu = _dof(n, per_batch) if dof is None else dof
        return _k(a, nu) * sd / math.sqrt(n) <= target

    # the detectable bias falls with n (its t quantiles with the dof, and 1 / sqrt(n)), so the first
    # count that reaches the target is found by bisection: the same count as trying each in turn,
    # with a few t quantiles instead of dozens (each a root search, ~1 ms at a pooled spread's dof)
    i = _first(lambda j: reached(steps[j]), 0, len(steps))
    return steps[i] if i < len(steps) else None


def replan_batches(var: float, spp: int, have: int, least: int, most: int, a: float, target: float,
                   per_batch: float = 1.0, moments: bool = False) -> int | None:
    """The first look's batch count (``_Run.replan``): the fewest batches, at least ``least`` and
    the ``have`` rendered, at which a per-sample variance ``var`` (:func:`look_variance`) at
    ``spp`` gives a detectable bias within ``target`` at threshold ``a`` with 99% power; None
    where more than ``most`` would be needed. Planned, as the pilot's plan, for the pooled
    spread's upper quantile (:func:`_quantile`): on the look's degrees of freedom where ``var``
    is read from the spread (its own scatter), on the final batches' where it is read from the
    ``moments`` (the final spread's scatter only)."""
    least = max(have, least)
    if not math.isfinite(var):
        return None
    q = _quantile(_dof(least, per_batch), False, per_batch) if least > 1 else 1.0
    n = batches_to_reach(math.sqrt(var * q / spp), least, a, target, most, per_batch)
    if moments and n is not None and n > least:
        # the fewest batches that reach the target at their own final spread's quantile (the look's
        # quantile, on fewer dof, is the larger: n reaches it; the condition stays true once it is)
        def reached(m: int) -> bool:
            nu = _dof(m, per_batch)
            return _k(a, nu) * math.sqrt(var * _quantile(nu, False, per_batch) / (spp * m)) <= target
        n = _first(reached, least, n)
    return None if n is None else max(least, n)


def plan_case(case, pilot, timing, ref, prof, alpha_thr: float, target: float, margin: bool = False,
              bounded: bool = False) -> Plan:
    """The plan of least predicted time among the profile's batch counts whose detectable
    bias reaches ``target`` (see the module; ``margin``: for the 99% upper quantile of the final
    spread, where no batches follow), within the profile's spp cap; at least 64 spp for a
    convergence check and enough per pixel for near-normal pixel means where the pilot's samples
    are skewed (up to PIXEL_FLOOR_MAX x the rest). If none reaches the target, the most batches at
    the cap (``capped``). A renderer that reports images only and does not declare independent
    pixels is planned from its image means' 90% bound with ``margin`` or ``bounded`` (no precision
    rounds follow), else from its pixels' spread guarded by its image means (MEANS_LCB), its
    planned batches sized for their spread's FIRST_STAGE_QUANTILE, its precision rounds capped at
    the bound plan's EXTEND_MAX x its samples (:attr:`Plan.extend`), and a budget fitting the bound
    plan's seconds (:attr:`Plan.room_seconds`)."""
    if margin or bounded:
        return _plan(case, pilot, timing, ref, prof, alpha_thr, target, margin, MEANS_UCB)
    p = _plan(case, pilot, timing, ref, prof, alpha_thr, target, margin, None)
    if _undeclared(case, pilot):
        # the rounds' cap stays the bound's: EXTEND_MAX x its plan's samples, in batches at this spp
        b = _plan(case, pilot, timing, ref, prof, alpha_thr, target, margin, MEANS_UCB)
        p = replace(p, extend=max(1.0, b.batches * b.spp / (p.batches * p.spp)) * EXTEND_MAX,
                    room_seconds=max(b.seconds, p.seconds), first_stage_quantile=FIRST_STAGE_QUANTILE)
    return p


def _undeclared(case, pilot) -> bool:
    """Whether the case's renderer reports images only (no moments) and does not declare
    independent pixels: planned from its pixels guarded by its image means, in a first stage."""
    return pilot.variances is None and not case.spec.independent_pixels


def _plan(case, pilot, timing, ref, prof, alpha_thr: float, target: float, margin: bool,
          quantile: float | None) -> Plan:
    """:func:`plan_case` with the image means (where they alone plan) read at ``quantile``; None:
    where precision rounds follow (the pixels' spread guarded by the image means, MEANS_LCB, and
    for an undeclared images-only renderer a first stage at FIRST_STAGE_QUANTILE)."""
    var = pilot_variance(pilot, ref, case.spec.independent_pixels, quantile)
    first = FIRST_STAGE_QUANTILE if quantile is None and _undeclared(case, pilot) else None
    # the bias test pools its spread over independent pixels (checks.global_mean_test): its t
    # quantiles are then nearly the z test's at any batch count
    per_batch = pixel_dof(pilot, ref) if case.spec.independent_pixels else 1.0
    target = target / registry.target_scale(case.checks)
    pixels = int(ref.mask.size)
    overhead, per_sample = render_cost(pilot, timing, pixels)
    if case.checks and all(registry.get(n).deterministic for n in case.checks):
        # exactness decides from any batch: one, at the profile's least spp (n* = 0: theory says
        # the estimator has no variance)
        return Plan(1, prof.min_spp, False, var, overhead + prof.min_spp * pixels * per_sample, "exact: one batch",
                    0.0)
    if registry.sample_checks_only(case):
        # every check skips this case (uniforms forced to an end): only the sample checks judge it,
        # sample by sample; the profile's fewest batches at its least spp
        B, spp = min(prof.choices(case.spec)), prof.floor_spp(case.spec)
        return Plan(B, spp, False, var, B * (overhead + spp * pixels * per_sample), "sample checks only")
    floors = [(prof.floor_spp(case.spec), "profile minimum")] + [(registry.get(n).min_spp, f"{n} minimum") for n in case.checks]
    floor, floor_by = max(floors, key=lambda f: f[0])
    skew_floor = any(registry.get(n).skew_floor for n in case.checks)
    k = float(norm_isf(alpha_thr / 2) + norm_isf(1 - POWER))
    limit = k * k * var / (target * target) if math.isfinite(var) else math.inf
    plans = []
    for B in prof.choices(case.spec):
        need = needed_spp(var, B, alpha_thr, target, margin, per_batch, first)
        spp = max(floor, int(math.ceil(need)) if math.isfinite(need) else prof.max_spp)
        by = "image-mean" if spp > floor else floor_by
        pixel_spp = 0
        if skew_floor and pilot.skewness:
            # near-normal pixel means for the per-pixel tests: granted up to PIXEL_FLOOR_MAX x what the
            # case needs otherwise; beyond, those tests are skipped with the samples they would need
            skew_b = int(math.ceil((pilot.skewness / checks.MAX_MEAN_SKEW) ** 2 / B))
            if skew_b > spp:
                if skew_b <= PIXEL_FLOOR_MAX * spp:
                    spp, by = skew_b, "pixel skew floor"
                else:
                    pixel_spp = skew_b
        capped = spp > prof.max_spp
        spp = min(spp, prof.max_spp)
        seconds = B * (overhead + spp * pixels * per_sample)
        expect = None
        if first is not None and math.isfinite(need):
            # a first stage: Stein's round is expected to take it to the expected spread's need, in
            # more batches at this spp (so the batch count is chosen by the seconds of the whole, its
            # t quantiles' share included, not of the first stage alone)
            grow = max(1.0, needed_spp(var, B, alpha_thr, target, margin, per_batch) / spp)
            seconds *= grow
            expect = int(math.ceil(B * grow - 1e-9))
        plans.append(Plan(B, spp, capped, var, seconds, "profile cap" if capped else by, limit, pixel_spp,
                          expected_batches=expect))
    # a plan that reaches the target before one that does not; the quickest of those; else most batches
    return min(plans, key=lambda p: (p.capped, -p.batches if p.capped else p.seconds))


def budget_groups(keys, linked) -> list:
    """The cases a budget keeps or leaves out together: ``keys`` in groups joined by ``linked``
    (pairs of keys judged together: a variance-order pair, a comparison, a tie), each group a
    sorted list, in the order of its first key."""
    parent = {k: k for k in keys}

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k
    for a, b in linked:
        if a in parent and b in parent:
            parent[root(a)] = root(b)
    groups: dict = {}
    for k in keys:
        groups.setdefault(root(k), []).append(k)
    return list(groups.values())


def fit_budget(seconds: dict, groups: list, budget: float, workers: int = 1) -> set:
    """The cases a budget of ``budget`` wall seconds verifies: whole groups (:func:`budget_groups`),
    cheapest first, while their predicted seconds (``seconds``: case key -> seconds of rendering in
    one process; None: unknown, never fitted) spread over ``workers`` processes fit. Cheapest first
    verifies the most cases a budget can (each case's plan is its own promise: a case is verified
    at the target or left out whole, never given fewer samples)."""
    cost = []
    for g in groups:
        s = [seconds.get(k) for k in g]
        cost.append((math.inf if any(x is None or not math.isfinite(x) for x in s) else float(sum(s)), g))
    kept, used = set(), 0.0
    for c, g in sorted(cost, key=lambda x: x[0]):
        if math.isfinite(c) and (used + c) / max(1, workers) <= budget:
            kept.update(g)
            used += c
    return kept
