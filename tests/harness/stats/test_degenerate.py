"""The checks fed degenerate and adversarial data: a verdict (finite p in [0, 1]) or a SKIP with
its reason, never a NaN p-value or a traceback. Property-based (hypothesis) over batch counts,
values from subnormal to 1e300, infinities and NaN."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from harness.stats import checks

FLOATS = st.one_of(st.floats(min_value=-1e300, max_value=1e300, allow_nan=False, allow_infinity=False),
                   st.sampled_from([0.0, 5e-324, -5e-324, 1e-310, 1e300, -1e300, math.inf, -math.inf, math.nan, 1.0]))


@st.composite
def stacks(draw):
    B = draw(st.integers(2, 12))
    vals = draw(st.lists(FLOATS, min_size=B * 4 * 3, max_size=B * 4 * 3))
    means = np.asarray(vals, float).reshape(B, 2, 2, 3)
    ref = np.asarray(draw(st.lists(st.sampled_from([0.0, 1e-300, 0.5, 1.0, 1e300]), min_size=12, max_size=12)),
                     float).reshape(2, 2, 3)
    mask = np.asarray(draw(st.lists(st.booleans(), min_size=4, max_size=4))).reshape(2, 2)
    return means, ref, mask


def _sane(res):
    assert res.skipped or (0.0 <= res.p_value <= 1.0), res
    assert res.skipped or not math.isnan(res.p_value), res
    if res.skipped:
        assert res.message.startswith("skipped: ") and len(res.message) > 12


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stacks(), st.sampled_from([0.0, 0.01]))
def test_global_mean_test_gives_a_verdict_or_a_reasoned_skip(data, tol):
    means, ref, mask = data
    _sane(checks.global_mean_test(means, ref, mask, 0.01, tolerance=tol))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stacks())
def test_pixel_tests_give_a_verdict_or_a_reasoned_skip(data):
    means, ref, mask = data
    for r in checks.pixel_tests(means, ref, mask, 0.01, testable=np.ones_like(mask)):
        _sane(r)


@pytest.mark.parametrize("case", ["two batches", "all equal", "1e300", "subnormal", "one infinite", "one nan"])
def test_named_degenerate_inputs(case):
    rng = np.random.default_rng(0)
    ref = np.full((2, 2, 3), 1.0)
    mask = np.ones((2, 2), bool)
    means = 1.0 + 0.01 * rng.normal(size=(8, 2, 2, 3))
    if case == "two batches":
        means = means[:2]
    elif case == "all equal":
        means = np.ones((8, 2, 2, 3))
    elif case == "1e300":
        means, ref = means * 1e300, ref * 1e300
    elif case == "subnormal":
        means, ref = means * 1e-310, ref * 1e-310
    elif case == "one infinite":
        means[3, 0, 0, 0] = np.inf
    elif case == "one nan":
        means[3, 0, 0, 0] = np.nan
    r = checks.global_mean_test(means, ref, mask, 0.01)
    _sane(r)
    if case in ("one infinite", "one nan"):
        assert r.skipped and "non-finite" in r.message
    if case in ("two batches", "all equal", "1e300", "subnormal"):
        assert not r.skipped and r.passed, r.message      # a correct estimator, at any scale


# ----------------------------------------------------------------- the other checks
# Each returns a verdict with a finite p in [0, 1] or a SKIP with its reason; the two documented
# refusals (theory gives zero variance: use zero_variance; zero error at a level: an exact
# estimator has no rate) are ValueErrors that say so, which the suite turns into a SKIP row.
POSITIVE = st.one_of(st.floats(min_value=0.0, max_value=1e300, allow_nan=False, allow_infinity=False),
                     st.sampled_from([0.0, 5e-324, 1e-310, 1e300, math.inf, math.nan, 1.0]))


def _verdict_or_refusal(fn, *args, refusals=(), **kw):
    try:
        res = fn(*args, **kw)
    except ValueError as e:
        assert any(r in str(e) for r in refusals), e
        return None
    _sane(res)
    assert not math.isnan(res.statistic) or res.skipped, res
    return res


@st.composite
def variance_stacks(draw):
    B = draw(st.integers(2, 10))
    v = np.asarray(draw(st.lists(POSITIVE, min_size=B * 12, max_size=B * 12)), float).reshape(B, 2, 2, 3)
    sig = np.asarray(draw(st.lists(st.sampled_from([0.0, 1e-300, 0.3, 1.0, 1e300]), min_size=12, max_size=12)),
                     float).reshape(2, 2, 3)
    mask = np.asarray(draw(st.lists(st.booleans(), min_size=4, max_size=4))).reshape(2, 2)
    return v, sig, mask


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(variance_stacks())
def test_variance_test_gives_a_verdict_or_a_reasoned_refusal(data):
    v, sig, mask = data
    _verdict_or_refusal(checks.variance_test, v, sig, mask, 0.01, refusals=("theory gives zero variance",))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stacks(), stacks())
def test_welch_global_gives_a_verdict_or_a_reasoned_skip(a, b):
    B = min(a[0].shape[0], b[0].shape[0])
    _verdict_or_refusal(checks.welch_global, a[0][:B], b[0][:B], a[2], 0.01)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stacks(), variance_stacks())
def test_zero_variance_is_deterministic_and_finite(data, vdata):
    means, ref, mask = data
    B = min(means.shape[0], vdata[0].shape[0])
    res = _verdict_or_refusal(checks.zero_variance, means[:B], vdata[0][:B], ref, mask)
    assert res is not None and res.p_value in (0.0, 1.0)
    # it passes only on exact data
    if res.passed and mask.any():
        assert np.all(np.isfinite(means[:B][:, mask])), res


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(stacks(), min_size=2, max_size=4))
def test_convergence_rate_gives_a_verdict_or_a_reasoned_refusal(levels):
    ref, mask = levels[0][1], levels[0][2]
    lv = [(8 * 4 ** k, m) for k, (m, _, _) in enumerate(levels)]
    _verdict_or_refusal(checks.convergence_rate, lv, ref, mask, 0.01,
                        refusals=("zero error at a level",))
