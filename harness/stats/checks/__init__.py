"""Statistical checks as pure functions returning :class:`~harness.stats.result.CheckResult`,
by family: :mod:`.mean` (the image-mean test), :mod:`.pixels` (per-pixel tests),
:mod:`.twosample` (a renderer against another), :mod:`.variance`, :mod:`.convergence`,
:mod:`.consistency` (a consistent estimator's bias ladder), :mod:`.samples` (seeds, non-finite
and out-of-range samples), :mod:`.shape` (the normality guard) and :mod:`._base` (what they share).

Inputs are stacks of independent batch means (B, H, W, 3), a reference image
(H, W, 3) and a mask (H, W) of pixels where the reference is exact. Every
decision comes from the data's own variance and a stated alpha; there is no
fixed tolerance on a Monte Carlo estimate and no variance floor: a pixel or
statistic with zero spread is handled explicitly (exact to rounding, or a
failure that says so).
"""
from ._base import FORMAT_FLOOR_ROUNDOFFS, JOHNSON_MIN_BATCHES, MAX_MEAN_SKEW, MAX_REL_SPREAD, NORMALITY_ALPHA, \
    ROUNDING, _tol_p
from .consistency import consistency_test, fit_power_law, rung_biases
from .convergence import convergence_rate
from .mean import BOUNDARY_REACH, POOL_GUARD, _johnson_p, batch_signs, boundary_concentration, channel_weights, \
    global_mean_test, per_batch_relative, pooled_spread, sign_test_p, unseen_event_floor
from .pixels import pixel_skew_ok, pixel_tests, testable_pixels
from .samples import nonfinite_check, pixel_range, sample_range_check, seed_check
from .shape import normality
from .twosample import two_stage_p, two_stage_terms, welch_global, welch_pixels
from .variance import variance_ordering, variance_test, variance_test_samples, zero_variance

__all__ = ["normality", "NORMALITY_ALPHA", "pixel_tests",
           "testable_pixels", "pixel_skew_ok", "global_mean_test",
           "pooled_spread", "POOL_GUARD", "channel_weights", "welch_global", "welch_pixels", "two_stage_terms", "two_stage_p",
           "variance_test", "variance_test_samples", "variance_ordering", "zero_variance", "convergence_rate", "consistency_test",
           "fit_power_law", "rung_biases",
           "nonfinite_check", "seed_check", "ROUNDING",
           "sample_range_check", "pixel_range", "unseen_event_floor", "per_batch_relative", "boundary_concentration",
           "BOUNDARY_REACH", "JOHNSON_MIN_BATCHES", "batch_signs", "sign_test_p",
           "FORMAT_FLOOR_ROUNDOFFS", "MAX_MEAN_SKEW", "MAX_REL_SPREAD", "_johnson_p", "_tol_p"]
