"""Checks on synthetic data with known answers: pass when right, fail when wrong."""
import math

import numpy as np
import pytest

from harness.batch import Batch, BatchError, stack
from harness.stats import Welford, checks, gof, multiple, power
from harness.stats.calibration import calibrate_one_sample, calibrate_two_sample, null_generators
from harness.stats.distributions import ks_test

ALPHA = 0.01


def _data(rng, bias=0.0, B=16, shape=(8, 8, 3), sd=0.1):
    ref = np.full(shape, 2.0)
    return ref, ref * (1 + bias) + rng.normal(0, sd, (B,) + shape), np.ones(shape[:2], bool)


# ------------------------------------------------------------- accumulators
def test_welford_matches_closed_form_and_merges():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, (500, 4))
    a, b = Welford((4,)), Welford((4,))
    for row in x[:200]:
        a.add(row)
    for row in x[200:]:
        b.add(row)
    m = a.merge(b)
    np.testing.assert_allclose(m.mean, x.mean(0), rtol=1e-12)
    np.testing.assert_allclose(m.variance, x.var(0, ddof=1), rtol=1e-10)


def test_welford_constant_input_has_exactly_zero_variance():
    w = Welford((3,))
    for _ in range(1000):
        w.add(np.array([0.1, 1e10, 7.3]))
    assert np.all(w.variance == 0.0)


def test_batch_validation_and_stack():
    with pytest.raises(BatchError, match=r"\(H, W, 3\)"):
        Batch(np.zeros((4, 4)), spp=1, seed=0)
    with pytest.raises(BatchError, match="spp"):
        Batch(np.zeros((4, 4, 3)), spp=0, seed=0)
    b1 = Batch(np.ones((2, 2, 3)), spp=4, seed=1, second_moment=np.ones((2, 2, 3)))
    b2 = Batch(np.ones((2, 2, 3)), spp=8, seed=2)
    with pytest.raises(BatchError, match="spp"):
        stack([b1, b2])
    s = stack([b1, b1])
    assert s.n == 2 and np.all(s.variances == 0)


# ------------------------------------------------------------- one sample
def test_unbiased_passes_and_biased_fails():
    rng = np.random.default_rng(1)
    ref, m, mask = _data(rng)
    assert checks.global_mean_test(m, ref, mask, ALPHA).passed
    for r in checks.pixel_tests(m, ref, mask, ALPHA):
        assert r.passed and r.assumes_independent_pixels
    ref, m, mask = _data(rng, bias=0.01)
    g = checks.global_mean_test(m, ref, mask, ALPHA)
    assert not g.passed and g.ci[0] > 0 and not g.assumes_independent_pixels
    assert g.bias == pytest.approx(0.01, abs=3 * (g.ci[1] - g.ci[0]))


def test_one_pixel_off_is_caught_by_max_z():
    rng = np.random.default_rng(2)
    ref, m, mask = _data(rng)
    m[:, 3, 4, :] += 0.1           # batch sd 0.1/sqrt(3) per channel mean: z ~ 0.1/(0.058/sqrt(12)) ~ 6
    chi, mz = checks.pixel_tests(m, ref, mask, ALPHA)
    assert not mz.passed
    assert np.nanargmax(np.abs(mz.maps["z"])) == np.ravel_multi_index((3, 4), ref.shape[:2])


def test_pixel_selection_uses_independent_data():
    # a rare-event pixel: most batches see nothing, a few see a lot
    rng = np.random.default_rng(21)
    ref = np.full((4, 4, 3), 0.1)
    mask = np.ones((4, 4), bool)
    m = rng.binomial(16, 0.1 / 16 * 0 + 1 / 160, (40, 4, 4, 1)) * 10.0 / 16 * 1.6 * np.ones(3)
    m = m * (0.1 / m.mean())
    chi, mz = checks.pixel_tests(m, ref, mask, ALPHA)
    assert chi.extra["untested"] > 0 and "too skewed" in chi.message


def test_zero_variance_pixels_are_handled_explicitly():
    ref = np.ones((4, 4, 3))
    mask = np.ones((4, 4), bool)
    exact = np.broadcast_to(ref, (12, 4, 4, 3)).copy()
    chi, mz = checks.pixel_tests(exact, ref, mask, ALPHA)
    assert chi.passed and mz.passed and chi.extra["exact_pixels"] == 16
    wrong = exact * 1.001
    chi, mz = checks.pixel_tests(wrong, ref, mask, ALPHA)
    # identical in every batch but not the reference: untestable per pixel (a discrete
    # estimator can repeat itself); the image-mean test and the zero-variance check decide
    assert chi.extra["stuck"] == 16 and "identical in every batch" in chi.message
    assert not checks.global_mean_test(wrong, ref, mask, ALPHA).passed
    z = checks.zero_variance(wrong, np.zeros_like(wrong), ref, mask)
    assert not z.passed and "should be exact" in z.message
    assert checks.zero_variance(exact * (1 + 1e-12), None, ref, mask).passed     # rounding, not noise
    assert checks.zero_variance(exact, np.zeros_like(exact), ref, mask).passed
    noisy = checks.zero_variance(exact, np.full_like(exact, 1e-6), ref, mask)
    assert not noisy.passed


def test_tolerance_turns_detection_into_a_test_of_practical_size():
    rng = np.random.default_rng(3)
    ref = np.full((8, 8, 3), 2.0)
    m = ref * (1 + 1e-4) + rng.normal(0, 1e-6, (16, 8, 8, 3))
    mask = np.ones((8, 8), bool)
    strict = checks.global_mean_test(m, ref, mask, ALPHA)
    assert not strict.passed                          # a tiny bias, detected at huge z
    tol = checks.global_mean_test(m, ref, mask, ALPHA, tolerance=1e-3)
    assert tol.passed and tol.tolerance == 1e-3 and tol.bias == pytest.approx(1e-4, rel=0.01)
    assert not checks.global_mean_test(m * 1.002, ref, mask, ALPHA, tolerance=1e-3).passed


def test_nan_count_fails_with_count():
    r = checks.nonfinite_check(3, 1000)
    assert not r.passed and "3 of 1000" in r.message
    assert checks.nonfinite_check(0, 10).passed


# ------------------------------------------------------------- two sample
def test_welch_two_sample():
    rng = np.random.default_rng(4)
    mask = np.ones((6, 6), bool)
    a = 1 + rng.normal(0, 0.1, (12, 6, 6, 3))
    b = 1 + rng.normal(0, 0.3, (20, 6, 6, 3))
    assert checks.welch_global(a, b, mask, ALPHA).passed
    assert checks.welch_pixels(a, b, mask, ALPHA).passed
    assert not checks.welch_global(a * 1.03, b, mask, ALPHA).passed


# ------------------------------------------------------------- variance
def test_variance_test_uses_fourth_moment():
    rng = np.random.default_rng(5)
    # lognormal samples: per-batch variance estimates are heavy-tailed
    B, spp = 40, 64
    x = rng.lognormal(0, 0.75, (B, spp, 4, 4, 3))
    sigma2 = (math.exp(0.75**2) - 1) * math.exp(0.75**2)
    v = x.var(1, ddof=1)
    mask = np.ones((4, 4), bool)
    assert checks.variance_test(v, np.full((4, 4, 3), sigma2), mask, ALPHA).passed
    assert not checks.variance_test(v, np.full((4, 4, 3), sigma2 * 0.8), mask, ALPHA).passed
    flat = x.reshape(-1)[:20000]
    assert checks.variance_test_samples(flat, sigma2, ALPHA).passed
    assert not checks.variance_test_samples(flat, sigma2 * 0.85, ALPHA).passed


def test_variance_ordering_one_sided():
    rng = np.random.default_rng(6)
    mask = np.ones((4, 4), bool)
    lo = rng.chisquare(30, (16, 4, 4, 3)) / 30 * 1.0
    hi = rng.chisquare(30, (16, 4, 4, 3)) / 30 * 2.0
    assert checks.variance_ordering(lo, hi, mask, ALPHA).passed
    assert not checks.variance_ordering(hi, lo, mask, ALPHA).passed


def test_convergence_rate_detects_a_bias_floor():
    rng = np.random.default_rng(7)
    ref = np.ones((4, 4, 3))
    mask = np.ones((4, 4), bool)
    levels = [(n, 1 + rng.normal(0, 1 / math.sqrt(n), (32, 4, 4, 3))) for n in (4, 16, 64, 256, 1024)]
    ok = checks.convergence_rate(levels, ref, mask, ALPHA)
    assert ok.passed and ok.extra["slope"] == pytest.approx(-0.5, abs=0.05)
    floor = [(n, m + 0.05) for n, m in levels]
    bad = checks.convergence_rate(floor, ref, mask, ALPHA)
    assert not bad.passed and "bias floor" in bad.message


# ------------------------------------------------------------- multiple comparisons
def test_holm_sidak_bh():
    rej, adj = multiple.holm([0.001, 0.04, 0.03, 0.5], 0.05)
    assert rej.tolist() == [True, False, False, False]
    np.testing.assert_allclose(adj, [0.004, 0.09, 0.09, 0.5])
    assert multiple.sidak(1e-20, 1000) == pytest.approx(1e-17, rel=1e-6)
    # BH thresholds i/m * alpha = 0.01, 0.02, 0.03, 0.04, 0.05: the largest i with p_(i) <= threshold is 2
    rej, q = multiple.benjamini_hochberg([0.001, 0.008, 0.039, 0.041, 0.9], 0.05)
    assert rej.tolist() == [True, True, False, False, False]
    rej, q = multiple.benjamini_hochberg([0.001, 0.008, 0.029, 0.041, 0.9], 0.05)
    assert rej.tolist() == [True, True, True, False, False]


def test_holm_controls_family_wise_error():
    rng = np.random.default_rng(8)
    fw = np.mean([multiple.holm(rng.random(20), 0.05)[0].any() for _ in range(4000)])
    assert fw <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / 4000)


# ------------------------------------------------------------- power
def test_sample_size_plan_reaches_target():
    b, spp = power.plan_samples(4.0, 0.01, ALPHA, batches=16)
    se = math.sqrt(4.0 / (b * spp))
    assert power.detectable_bias(se, b - 1, ALPHA) <= 0.01 * 1.0001
    with pytest.raises(ValueError, match="target_bias"):
        power.plan_samples(1.0, 0.0, ALPHA)


# ------------------------------------------------------------- goodness of fit
def test_chi2_gof_over_domains():
    rng = np.random.default_rng(9)
    x = rng.random(50000) ** 0.5                                     # pdf 2x on [0,1]
    assert gof.chi2_gof(x, lambda t: 2 * t, gof.Interval(), ALPHA, res=40).passed
    assert not gof.chi2_gof(x, lambda t: 1.0 + 0 * t, gof.Interval(), ALPHA, res=40).passed
    z = 1 - 2 * rng.random(40000)
    phi = 2 * math.pi * rng.random(40000)
    w = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], 1)
    sph = gof.SphereDomain()
    assert gof.chi2_gof(w, lambda v: np.full(len(v), 1 / (4 * math.pi)), sph, ALPHA, res=(16, 32)).passed
    up = w[w[:, 2] > 0]
    res = gof.chi2_gof(up, lambda v: np.full(len(v), 1 / (4 * math.pi)), sph, ALPHA, res=(16, 32))
    assert not res.passed


# ------------------------------------------------------------- calibration
@pytest.mark.parametrize("dist", ["normal", "lognormal"])
def test_p_values_are_uniform_under_the_null(dist):
    g = null_generators()[dist]
    c1 = calibrate_one_sample(g, n_sets=400, seed=11)
    c2 = calibrate_two_sample(g, n_sets=300, seed=12)
    # KS at 0.001 on the calibration itself (fixed seeds; see test_false_positive_rate for many seeds)
    assert c1.ks_p > 1e-3 and c2.ks_p > 1e-3


def test_advertised_detectable_bias_is_caught_99_percent_of_the_time():
    g = null_generators()["normal"]
    # true standard error of the per-batch statistic: sd 0.5 per sample, 32 spp, 16 pixels, 3 channels,
    # relative to a total of 16 per channel -> var = 0.25 / (16 * 32 * 3) per batch
    se = math.sqrt(0.25 / (16 * 32 * 3) / 16)
    det = power.detectable_bias(se, 15, ALPHA)
    c = calibrate_one_sample(g, n_sets=600, seed=13, bias=det)
    # one-sided binomial test of H0: power >= 0.99 at level 0.001
    n, k = 600, int(round(c.rejection_rate * 600))
    from harness.stats.distributions import betainc
    p_low = float(betainc(n - k, k + 1, 0.01)[0]) if k < n else 1.0   # P(X <= k | p = 0.99)
    assert p_low > 1e-3, f"power {c.rejection_rate:.3f} at the advertised bias {det:.4g}"


@pytest.mark.slow
@pytest.mark.parametrize("dist", ["normal", "lognormal", "exponential"])
def test_false_positive_rate_across_many_seeds(dist):
    g = null_generators()[dist]
    rates = [calibrate_one_sample(g, n_sets=200, seed=s).rejection_rate for s in range(20)]
    n = 200 * 20
    rate = float(np.mean(rates))
    assert abs(rate - ALPHA) <= 4 * math.sqrt(ALPHA * (1 - ALPHA) / n), rate
    ks_p = ks_test(np.concatenate([calibrate_two_sample(g, n_sets=200, seed=100 + s).p_values for s in range(5)]))[1]
    assert ks_p > 1e-3


def test_welch_pixels_fails_on_one_shifted_pixel():
    rng = np.random.default_rng(31)
    mask = np.ones((6, 6), bool)
    a = 1 + rng.normal(0, 0.1, (16, 6, 6, 3))
    b = 1 + rng.normal(0, 0.1, (16, 6, 6, 3))
    a[:, 2, 3, :] += 0.2
    r = checks.welch_pixels(a, b, mask, ALPHA)
    assert not r.passed and np.nanargmax(np.abs(r.maps["z"])) == np.ravel_multi_index((2, 3), (6, 6))


def test_welch_pixels_leave_out_a_pixel_one_side_never_reached():
    """A pixel whose samples were all zero on one side (a light that side's technique reaches
    too rarely for its samples: found on a user scene, brdf against mis-power, 6 of 16 seeds
    failing on one such pixel) is untested and counted, not a |z| from the other side's spread;
    a shifted pixel that both sides reach still fails."""
    rng = np.random.default_rng(33)
    mask = np.ones((6, 6), bool)
    a = 1 + rng.normal(0, 0.1, (32, 6, 6, 3))
    b = 1 + rng.normal(0, 0.1, (32, 6, 6, 3))
    a[:, 1, 1, :] = 0.0
    b[:, 1, 1, :] = np.abs(rng.normal(0, 1e-3, (32, 3)))
    r = checks.welch_pixels(a, b, mask, ALPHA)
    assert r.passed and r.extra["untested"] == 1 and "1 pixels untested" in r.message
    assert np.isnan(r.maps["z"][1, 1])
    a[:, 4, 4, :] += 0.2
    assert not checks.welch_pixels(a, b, mask, ALPHA).passed


def test_seed_check_pass_exact_and_fail():
    rng = np.random.default_rng(32)
    ref = np.ones((3, 3, 3))
    mask = np.ones((3, 3), bool)
    noisy = 1 + rng.normal(0, 0.1, (4, 3, 3, 3))
    assert checks.seed_check(noisy, (1, 2, 3, 4), ref, mask).passed
    same_exact = np.broadcast_to(ref, (4, 3, 3, 3))
    assert checks.seed_check(same_exact, (1, 2, 3, 4), ref, mask).passed
    same_noisy = np.broadcast_to(noisy[0], (4, 3, 3, 3))
    r = checks.seed_check(same_noisy, (1, 2, 3, 4), ref, mask)
    assert not r.passed and "ignores its seed" in r.message


def test_pixel_skew_rule():
    assert checks.pixel_skew_ok(2.0, 10_000)[0]              # 2 / 100 = 0.02
    ok, why = checks.pixel_skew_ok(10.0, 400)                 # 10 / 20 = 0.5
    assert not ok and "needs ~10000 samples" in why
    assert checks.pixel_skew_ok(None, 1)[0]                   # no third moments: no verdict here


def test_johnson_p_holds_its_level_and_rejects_a_shift():
    """Johnson's skewness-corrected t (the image-mean p-value from 24 batches on): at its level on
    normal data, nearer it than the plain t on right-skewed batch means (a lognormal factor per
    render, sigma 0.3: the plain t's lower tail is anti-conservative), and it rejects a shift.
    Binomial bounds are 4 sd over 4000 sets."""
    from harness.stats.checks import _johnson_p, _tol_p
    rng = np.random.default_rng(12)
    n, B, a = 4000, 32, 0.01
    bound = 4 * math.sqrt(a * (1 - a) / n)
    normal = np.mean([_johnson_p(rng.normal(0, 1, B), 0.0) <= a for _ in range(n)])
    assert abs(normal - a) <= bound
    skewed = [rng.lognormal(-0.045, 0.3, B) - 1 for _ in range(n)]
    j = np.mean([_johnson_p(g, 0.0) <= a for g in skewed])
    plain = np.mean([_tol_p(g.mean(), g.std(ddof=1) / math.sqrt(B), B - 1, 0.0) <= a for g in skewed])
    assert abs(j - a) <= bound and j < plain
    shifted = np.mean([_johnson_p(rng.normal(0.8, 1, B), 0.0) <= a for _ in range(200)])
    assert shifted > 0.9
    # with a tolerance: inside it is not rejected, well outside it is
    assert _johnson_p(rng.normal(0.0, 0.01, B), 0.05) > 0.5
    assert _johnson_p(rng.normal(0.2, 0.01, B), 0.05) < 1e-6


def test_johnson_p_rejects_a_large_bias_whatever_the_skew():
    """Johnson's t1 alone is a quadratic in the shift: a bias of -6% at t = -52 with right-skewed
    batch means read as p = 1 (furnace diagnose, broken:no-rr-division with BSDF sampling, 24
    batches). With Hall's cubic term the statistic is monotone: far from the null it rejects, and
    p falls as the shift grows, for either sign of the skew."""
    from harness.stats.checks import _johnson_p
    rng = np.random.default_rng(1)
    for sign in (1.0, -1.0):
        base = sign * (rng.lognormal(0.0, 0.8, 24) - math.exp(0.32))
        ps = [_johnson_p(shift + 0.004 * base, 0.0) for shift in (-0.06, -0.02, -0.005, 0.005, 0.02, 0.06)]
        assert ps[0] < 1e-12 and ps[-1] < 1e-12, (sign, ps)
        assert ps[0] <= ps[1] <= ps[2] and ps[-1] <= ps[-2] <= ps[-3], (sign, ps)


def test_chi2_gof_keeps_its_tables_and_writes_them_where_it_fails(tmp_path):
    """A failing chi-square leaves its evidence: the observed and expected counts per cell and
    their difference, as Mitsuba's chi2 writes its tables; the Sidak level comes from test_count."""
    x = np.sqrt(np.random.default_rng(21).random(50_000))          # density 2t on [0, 1]
    bad = gof.chi2_gof(x, lambda t: 1.0 + 0 * t, gof.Interval(), 0.01, res=10, test_count=5)
    assert not bad.passed and bad.alpha == pytest.approx(1 - 0.99 ** (1 / 5))
    assert bad.maps["observed"].sum() == 50_000 and bad.maps["expected"].sum() == pytest.approx(50_000)
    from pathlib import Path
    text = Path(gof.write_tables(bad, tmp_path / "t.txt")).read_text()
    assert text.count("# expected") == 1 and text.count("# observed (") == 1 and "# observed - expected" in text
    good = gof.chi2_gof(x, lambda t: 2 * t, gof.Interval(), 0.01, res=10, test_count=5)
    assert good.passed
