"""Verdicts keep their promise: a bias test that does not reject is PASS only if its detectable
bias at Holm's strictest threshold is within the target; with a tolerance, only if the bias is
shown within it; a t test on far-from-normal batch means does not FAIL but is INCONCLUSIVE; the
planner makes a correct case reach the target."""
import math
from dataclasses import replace

import numpy as np
import pytest

from harness.stats import checks
from harness.stats.power import detectable_bias
from harness.suite import Settings
from harness.suite.plan import EXTEND_MAX, batches_to_reach, plan_case
from harness.suite.cases import PROFILES, Case
from harness.suite.verdict import EXIT_CODES, Row, Verdict, decide


def _row(g, *, spp=16, tolerance=0.0, side=16):
    """An image-mean row from per-batch relative errors g (reference 1 on a side x side image;
    16 x 16 x 16 spp x 16 batches: the unseen-event floor, 7e-5, is below every bias here)."""
    g = np.asarray(g, float)
    means = (1.0 + g)[:, None, None, None] * np.ones((len(g), side, side, 3))
    r = checks.global_mean_test(means, np.ones((side, side, 3)), np.ones((side, side), bool), 0.01,
                                tolerance=tolerance)
    return Row("case", r, spp=spp, batches=len(g), key="k")


def _g(sd, n=16, mean=0.0, seed=0):
    """n per-batch errors with exactly this mean and sample sd (normal shape)."""
    z = np.random.default_rng(seed).normal(size=n)
    return mean + (z - z.mean()) / z.std(ddof=1) * sd


def _decide(rows, **kw):
    return decide(rows, Settings(**kw))


def test_pass_needs_a_detectable_bias_within_the_target():
    # one row: threshold alpha = 0.01; det = (t_{0.995,15} + t_{0.99,15}) sd / 4 = 1.39 sd
    small = _decide([_row(_g(0.005))])[0]
    large = _decide([_row(_g(0.009))])[0]
    assert small.status == "PASS" and small.detectable <= 0.01
    assert large.status == "INCONCLUSIVE" and large.detectable > 0.01
    assert "not the target" in large.reason and large.needs_spp > 16
    # the spp it asks for does reach the target (se shrinks as 1 / sqrt(spp))
    assert detectable_bias(large.check.se * math.sqrt(16 / large.needs_spp), 15, 0.01) <= 0.0100001
    biased = _decide([_row(_g(0.003, mean=0.03))])[0]
    assert biased.status == "FAIL"


def test_the_threshold_is_holms_strictest_over_the_family():
    # det = 1.39 sd at alpha 0.01 (alone), 1.96 sd at alpha 1e-4 (one of 100)
    g = _g(0.006)
    alone = _decide([_row(g)])[0]
    among = _decide([_row(g)] + [_row(_g(0.0005, seed=k)) for k in range(99)])[0]
    assert alone.detectable < among.detectable          # alpha / 1 against alpha / 100
    assert alone.status == "PASS" and among.status == "INCONCLUSIVE"


def test_tolerance_pass_needs_the_bias_shown_within_it():
    # |bias| + t_{0.99,15} sd / 4 against the tolerance 0.01
    inside = _decide([_row(_g(0.001, mean=0.001), tolerance=0.01)], tolerance=0.01)[0]
    unclear = _decide([_row(_g(0.006, mean=0.008), tolerance=0.01)], tolerance=0.01)[0]
    outside = _decide([_row(_g(0.003, mean=0.05), tolerance=0.01)], tolerance=0.01)[0]
    assert inside.status == "PASS"
    assert unclear.status == "INCONCLUSIVE" and "not within the tolerance" in unclear.reason
    assert outside.status == "FAIL"


def test_a_fail_on_far_from_normal_batch_means_is_inconclusive():
    """Batch means whose sample shows a heavy right tail (2 of 20 far above the rest) and whose
    mean the plain t test (fewer than JOHNSON_MIN_BATCHES) rejects: not a calibrated FAIL. The
    same shift with normal batch means stays a FAIL. (A tail the sample does not contain cannot
    be seen: the guard acts on what it sees.)"""
    g = _g(0.001, n=20, mean=0.01)
    g[:2] += [0.04, 0.1]
    heavy = _decide([_row(g)])[0]
    assert heavy.check.p_value <= 0.01                    # the t test alone would say FAIL
    assert heavy.check.extra["normality"]["p"] <= checks.NORMALITY_ALPHA
    assert heavy.status == "INCONCLUSIVE" and "not near-normal" in heavy.reason and "batches" in heavy.reason
    shifted = _decide([_row(_g(0.001, n=20, mean=0.01))])[0]
    assert shifted.status == "FAIL" and shifted.check.extra["normality"]["p"] > checks.NORMALITY_ALPHA


def test_normality_rejects_at_its_level_on_normal_data_and_sees_heavy_tails():
    rng = np.random.default_rng(4)
    null = np.mean([checks.normality(rng.normal(size=16))["p"] <= 0.01 for _ in range(4000)])
    assert 0.005 <= null <= 0.016                         # 1% +- 3 binomial sd
    heavy = np.mean([checks.normality(rng.standard_t(2, size=32))["p"] <= 0.01 for _ in range(500)])
    assert heavy > 0.5
    assert not checks.normality([1.0] * 12)["tested"]


def test_the_normality_p_from_its_first_draws_decides_as_the_whole_null_sample():
    """A normality p-value far above the threshold is read from the null sample's first 20,000
    draws (a tenth of its cost), which are the first draws of the whole 200,000: every decision at
    NORMALITY_ALPHA is the whole sample's, and every p below 0.01 is the whole sample's exactly."""
    from harness.stats.checks import shape
    dkw = math.sqrt(math.log(2 / 1e-6) / (2 * shape.FIRST_DRAWS))   # a sample's tail from its law's, P < 1e-6
    for n in (8, 24, 64):
        full = shape._normality_null(n)
        assert np.array_equal(shape._normality_null(n, shape.FIRST_DRAWS),
                              np.sort(shape._normality_null.__wrapped__(n, shape.FIRST_DRAWS)))
        for stat in np.r_[np.linspace(0.0, 12.0, 2000), full[-400:]]:
            whole = (1.0 + full.size - np.searchsorted(full, stat, side="left")) / (full.size + 1.0)
            p = shape._null_p(n, float(stat))
            assert (p <= checks.NORMALITY_ALPHA) == (whole <= checks.NORMALITY_ALPHA)
            assert p == whole or (p > 0.01 and abs(p - whole) < dkw)


def test_exit_codes():
    def v(*statuses):
        return Verdict([Row("c", checks.nonfinite_check(0, 1), status=s) for s in statuses], 0.01, 0.01, "r")
    assert v("PASS", "SKIP").exit_code == EXIT_CODES["pass"] == 0
    assert v("PASS", "INCONCLUSIVE").exit_code == EXIT_CODES["inconclusive"] == 3
    assert v("FAIL", "INCONCLUSIVE").exit_code == EXIT_CODES["fail"] == 1


class _Pilot:
    """A pilot stack stand-in: per-sample variances of a 1-pixel image (without ``moments``, none),
    batch means, timings."""

    def __init__(self, var, spp=8, n=4, rng=None, moments=True):
        rng = rng or np.random.default_rng(0)
        self.spp = spp
        self.variances = np.full((n, 1, 1, 3), var) if moments else None   # (None: a renderer of images only)
        self.means = 1.0 + rng.normal(0, math.sqrt(var / spp), (n, 1, 1, 1)) * np.ones((n, 1, 1, 3))
        self.seconds = np.full(n, 0.01)
        self.skewness = None


class _Ref:
    value = np.ones((1, 1, 3))
    mask = np.ones((1, 1), bool)


def _rounds(rng, plan, true_var, a, target, bias=0.0, rounds=None, skew=0.0, stein=False):
    """Per-batch errors of a case run as the suite runs it: the plan's batches, then rounds of
    batches_to_reach from the spread so far (never the mean), up to EXTEND_MAX x the plan."""
    sd = math.sqrt(true_var / plan.spp)

    def draw(n):
        if skew:
            z = rng.lognormal(0, skew, n)
            z = (z - math.exp(skew ** 2 / 2)) / math.sqrt((math.exp(skew ** 2) - 1) * math.exp(skew ** 2))
        else:
            z = rng.normal(0, 1, n)
        return bias + sd * z
    return _precision(draw(plan.batches), draw, plan, a, target, rounds, stein)


def _precision(g, draw, plan, a, target, rounds=None, stein=False):
    """The precision rounds after per-batch errors g: batches_to_reach from the spread so far,
    up to the plan's most batches (EXTEND_MAX x, or the bound's: ``draw(n)``: n more per-batch errors).
    ``stein``: the one round of a test on the image means alone (run.batches_needed), from the
    spread of g on its dof."""
    from harness.suite.run import PRECISION_ROUNDS
    if stein:
        n = batches_to_reach(g.std(ddof=1), len(g), a, target, plan.most_batches, dof=len(g) - 1)
        n = plan.most_batches if n is None else n
        return np.concatenate([g, draw(n - len(g))]) if n > len(g) else g
    for _ in range(PRECISION_ROUNDS if rounds is None else rounds):
        n = batches_to_reach(g.std(ddof=1), len(g), a, target, plan.most_batches)
        n = plan.most_batches if n is None else n
        if n <= len(g):
            break
        g = np.concatenate([g, draw(n - len(g))])
    return g


@pytest.mark.parametrize("var", [0.02, 0.5])
def test_the_plan_and_its_precision_rounds_reach_the_target_on_the_final_data(var):
    """Batches drawn with the planned B x spp and the true variance: the plan alone aims at the
    expected spread (about half the runs reach the target with its batches alone); with the
    batches the precision rule adds, the detectable bias at the threshold is within the target
    in >= 98% of 400 runs. With the variance underestimated 2x, the rounds still reach it."""
    a, target = 0.01 / 50, 0.01
    case = Case("open-furnace-diffuse", "reference:light", ("unbiased",), 1)
    p = plan_case(case, _Pilot(var), None, _Ref(), PROFILES["full"], a, target)
    assert not p.capped
    rng = np.random.default_rng(5)

    def det(g):
        return detectable_bias(g.std(ddof=1) / math.sqrt(len(g)), len(g) - 1, a)
    alone = np.mean([det(_rounds(rng, p, var, a, target, rounds=0)) <= target for _ in range(400)])
    assert 0.2 < alone < 0.8
    assert np.mean([det(_rounds(rng, p, var, a, target)) <= target for _ in range(400)]) >= 0.98
    wrong = plan_case(case, _Pilot(var / 2), None, _Ref(), PROFILES["full"], a, target)
    assert np.mean([det(_rounds(rng, wrong, var, a, target)) <= target for _ in range(400)]) >= 0.98
    # the rule asks for no batches where the spread is within the plan, more where it is wider
    sd = math.sqrt(var / p.spp)
    assert batches_to_reach(0.9 * sd, p.batches, a, target, 4 * p.batches) == p.batches
    assert batches_to_reach(1.3 * sd, p.batches, a, target, 4 * p.batches) > p.batches
    assert batches_to_reach(3 * sd, p.batches, a, target, 4 * p.batches) is None


@pytest.mark.parametrize("skew", [0.0, 0.5])
def test_precision_rounds_keep_the_level_and_the_power(skew):
    """The rule reads the spread only, so the t test after it keeps its level: a correct case (no
    bias) rejects at a = 0.05 in at most 5% of 4000 runs (plus three binomial sd), normal or
    lognormal-skewed batch means (a rule that reads the mean does not: 0.15); a bias at the target
    rejects at the Holm threshold in >= 97% of 1000 runs (the promise is 99%)."""
    from harness.stats.distributions import t_sf
    var = 0.5
    case = Case("open-furnace-diffuse", "reference:light", ("unbiased",), 1)
    rng = np.random.default_rng(11)

    def rejects(g, a):
        t = g.mean() / (g.std(ddof=1) / math.sqrt(len(g)))
        return 2 * float(t_sf(abs(t), len(g) - 1)) <= a
    a = 0.05
    p = plan_case(case, _Pilot(var), None, _Ref(), PROFILES["quick"], a, 0.01)
    fp = np.mean([rejects(_rounds(rng, p, var, a, 0.01, skew=skew), a) for _ in range(4000)])
    assert fp <= a + 3 * math.sqrt(a * (1 - a) / 4000), fp
    if not skew:
        # the test has teeth: a rule that reads the mean (more batches while the test does not reject)
        # breaks the level (measured 0.15)
        def peeking():
            g = rng.normal(0, math.sqrt(var / p.spp), p.batches)
            for _ in range(6):
                if rejects(g, a) or len(g) >= EXTEND_MAX * p.batches:
                    break
                g = np.concatenate([g, rng.normal(0, math.sqrt(var / p.spp), p.batches // 2)])
            return rejects(g, a)
        assert np.mean([peeking() for _ in range(4000)]) > a + 3 * math.sqrt(a * (1 - a) / 4000)
    a = 0.01 / 50
    p = plan_case(case, _Pilot(var), None, _Ref(), PROFILES["quick"], a, 0.01)
    power = np.mean([rejects(_rounds(rng, p, var, a, 0.01, bias=0.01, skew=skew), a) for _ in range(1000)])
    assert power >= 0.97, power


def test_spending_sums_to_the_looks_alpha_and_early_looks_spend_little():
    from harness.suite.plan import look_batches, obf_spending
    s = obf_spending(0.005)
    assert abs(sum(s) - 0.005) < 1e-15 and s[0] < 1e-7 and s[1] < 1e-4 and s[-1] > 0.0049
    assert look_batches(32) == [8, 16, 32] and look_batches(12) == [8, 12] and look_batches(6) == [6]


def test_a_failing_case_stops_at_an_interim_look(tmp_path):
    """A wrong estimator (light pdf off by 2: a 50% bias) fails at the first interim look and renders
    a quarter of its planned batches; a correct one renders them all."""
    from harness.store import RunStore
    from harness.suite import Case, run_suite
    store = RunStore(tmp_path)
    cases = [Case("disk-light-plane", "reference:broken:light-pdf-x2", ("unbiased",), 8),
             Case("disk-light-plane", "reference:light", ("unbiased",), 8)]
    v = run_suite(cases, settings=Settings(), store=store, run_id=store.create_run("t", {}), workers=1)
    rows = {r.case: r for r in v.rows if r.check.name == "image-mean"}
    bad, good = rows["disk-light-plane / broken:light-pdf-x2"], rows["disk-light-plane / light"]
    assert bad.status == "FAIL" and good.status == "PASS"
    from harness.suite.plan import look_batches
    first = look_batches(v.plans["disk-light-plane / broken:light-pdf-x2"]["batches"])[0]
    assert bad.batches == first < good.batches and first <= v.plans["disk-light-plane / light"]["batches"] // 4 + 1
    assert any("stopped 1 cases early" in n for n in v.notes)


@pytest.mark.slow
def test_a_planted_bias_at_the_target_is_caught_and_a_correct_renderer_is_not_flagged(tmp_path):
    """Our tracer through the renderer path of a run (the cases of ``furnace validate``), 20 seeds
    (held out: 101-120): with a planted gain of 1 + target every case FAILs, never PASSes; with
    gain 1 no run has a FAIL. Measured this way by benchmarks/calibrate_verdicts.py over seeds
    1-20 too (README, "Calibration")."""
    from harness.renderers.spec import RendererSpec
    from harness.store import RunStore
    from harness.suite import build_cases, run_suite
    outcomes = {1.01: [], 1.0: []}
    for gain in outcomes:
        spec = RendererSpec.parse("reference:mis-power", gain=gain)
        for seed in range(101, 121):
            st = Settings(command="validate", renderer=spec, scenes=("sphere-light-plane", "rect-lights-plane"),
                          seed=seed)
            plan = build_cases(st)
            store = RunStore(tmp_path / f"{gain}-{seed}")
            v = run_suite(plan.cases, settings=st, store=store, run_id=store.create_run("t", {}), workers=1)
            per_case = {}
            for r in v.rows:
                per_case.setdefault(r.case, set()).add(r.status)
            outcomes[gain].append(per_case)
    caught = [("FAIL" in s) for run in outcomes[1.01] for s in run.values()]
    print(f"\nplanted bias at the target: {sum(caught)} of {len(caught)} cases FAIL")
    assert all(caught)
    flagged = sum(any("FAIL" in s for s in run.values()) for run in outcomes[1.0])
    print(f"correct: {flagged} of 20 runs with a FAIL (alpha 0.01)")
    # binomial: P(X >= flagged | p = 0.01, n = 20) must not be tiny
    from harness.stats.distributions import betainc
    assert (float(betainc(flagged, 20 - flagged + 1, 0.01)[0]) if flagged else 1.0) > 1e-3


def test_an_excess_within_reach_of_unseen_zeros_is_not_called_bias():
    # A correct non-negative estimator whose samples are 0 with probability p (a near-delta GGX lobe
    # sampled by visible normals: wi below the horizon) and 1 / (1 - p) otherwise: a run of N samples
    # that drew no zero sits at +p with zero spread. Found by `furnace stress` (ggx-alpha@0.01, brdf:
    # +5.4e-5, FAIL, against p ~ 0.54 alpha^2).
    p, N = 5e-5, 16 * 16 * 16 * 16                  # N p = 3.3: such a run has probability 0.037 > alpha
    g = np.full(16, 1.0 / (1.0 - p) - 1.0)
    unseen = _decide([_row(g)])[0]
    assert unseen.check.passed is False and unseen.status == "INCONCLUSIVE"
    assert "no sample reached" in unseen.reason and unseen.detectable >= math.log(100) / N
    assert unseen.needs_spp * 16 * 256 * g[0] > math.log(100)        # the spp it asks for would see them
    # the same excess with 16x the samples per batch is beyond the floor: bias
    assert _decide([Row("case", unseen.check, spp=256, batches=16, key="k")])[0].status == "FAIL"
    # and a deficit is never explained this way (unseen events push a non-negative mean down only)
    assert _decide([_row(-g)])[0].status == "FAIL"


def test_pixels_no_sample_reached_make_a_deficit_inconclusive_not_a_failure():
    # Found by `furnace stress` (phong-exponent@1e5, environment sampling: no sample of the run
    # landed in the 1e-5-wide lobe, every sphere pixel was 0, the background exact: -34%, FAIL).
    B = 16
    ref = np.ones((8, 8, 3))
    means = np.ones((B, 8, 8, 3)) + 0.01 * np.random.default_rng(3).normal(size=(B, 8, 8, 3))
    means[:, 2:5, 2:5] = 0.0                          # 9 pixels never reached
    row = Row("case", checks.global_mean_test(means, ref, np.ones((8, 8), bool), 0.01), spp=64, batches=B, key="k")
    dark = _decide([row])[0]
    assert dark.check.passed is False and dark.status == "INCONCLUSIVE" and "every sample was zero" in dark.reason
    # ... but a deficit elsewhere in the image still fails
    means[:, 6:] *= 0.9
    row = Row("case", checks.global_mean_test(means, ref, np.ones((8, 8), bool), 0.01), spp=64, batches=B, key="k")
    assert _decide([row])[0].status == "FAIL"


class _Stack:
    """Main batches of a side x side image with independent pixels (per-sample variance ``var``
    per pixel-channel, the channels of a sample equal), reference 1; ``moments``: the renderer
    reports per-sample variances (exactly ``var``) instead."""

    def __init__(self, g_pix, spp, var=None):
        self.means = 1.0 + g_pix
        self.spp = spp
        self.variances = None if var is None else np.full(g_pix.shape, var)


def _pixels(rng, n, spp, var, side=8, bias=0.0):
    return np.broadcast_to(bias + rng.normal(0, math.sqrt(var / spp), (n, side, side, 1)), (n, side, side, 3))


def test_the_first_looks_variance_is_the_statistics_from_each_pixels_spread():
    """spread_variance reads each pixel's spread, not the image mean's: for an 8 x 8 image of
    independent pixels its estimate of the image-mean statistic's per-sample variance, var / 64,
    is within 5% from 12 batches (the image mean's own spread, 11 degrees of freedom, would
    scatter by 40%), and moments change nothing; pixels that share their noise (what a wide
    filter does) are caught by the image spread's lower bound."""
    from harness.suite.plan import spread_variance
    rng = np.random.default_rng(3)
    ref = type("R", (), {"value": np.ones((8, 8, 3)), "mask": np.ones((8, 8), bool)})()
    var, spp = 0.5, 16
    est = [spread_variance(_Stack(_pixels(rng, 12, spp, var), spp), ref) for _ in range(200)]
    assert abs(np.median(est) / (var / 64) - 1) < 0.05 and np.std(est) / np.mean(est) < 0.1
    pix = _pixels(rng, 12, spp, var)
    assert spread_variance(_Stack(pix, spp, var=var), ref) == spread_variance(_Stack(pix, spp), ref)
    # every pixel the same noise: the image mean's variance is var, not var / 64
    shared = rng.normal(0, math.sqrt(var / spp), (12, 1, 1, 1)) * np.ones((12, 8, 8, 3))
    assert spread_variance(_Stack(shared, spp), ref) > 0.2 * var


@pytest.mark.parametrize("rho", [0.0, 0.5, 1.0])
def test_the_pilot_combines_the_channels_with_their_correlation(rho):
    """The image-mean statistic averages three channels' relative errors. A pilot of our tracer
    (moments: each channel's variance) combines them with the channels' correlation measured
    over its batches: for channels of variances 1, 2 and 3 at correlation rho, the statistic's
    per-sample variance is a^T S a with a = 1/3; the pilot's estimate is within 15% of it (the
    Cauchy-Schwarz bound it replaces, 1.6x that at rho = 0: every rho taken as 1)."""
    from harness.suite.plan import pilot_variance
    rng = np.random.default_rng(7)
    v = np.array([1.0, 2.0, 3.0])
    S = rho * np.sqrt(np.outer(v, v)) + (1 - rho) * np.diag(v)
    true = float(np.full(3, 1 / 3) @ S @ np.full(3, 1 / 3))
    n, spp, side = 4, 8, 12
    L = np.linalg.cholesky(S + 1e-12 * np.eye(3))
    noise = rng.normal(size=(n, side, side, 3)) @ L.T / math.sqrt(spp)
    pilot = type("P", (), {"means": 1.0 + noise, "spp": spp, "variances": np.broadcast_to(v, (n, side, side, 3)),
                           "seconds": np.full(n, 0.01), "skewness": None})()
    ref = type("R", (), {"value": np.full((side, side, 3), 1.0 / side ** 2), "mask": np.ones((side, side), bool)})()
    # (reference totals 1 per channel: a = 1/3; the pixels' variances sum to 144 v per total)
    est = pilot_variance(pilot, ref) / side ** 2
    assert abs(est / true - 1) < 0.15, (est, true)
    bound = float((np.sqrt(v).sum() / 3) ** 2)
    assert rho == 1.0 or bound > 1.15 * true


def test_an_images_only_pilot_reads_each_pixels_spread_where_pixels_are_independent():
    """A renderer that reports images only (no moments): with independent pixels its pilot is
    planned from each pixel's spread over the 8 batches (P x 7 degrees of freedom: within 10% of
    the truth here), declared or not where precision rounds follow (``quantile`` None), and
    undeclared, guarded by the image means' 90% lower bound (MEANS_LCB): where one random factor
    per batch correlates every pixel, the pixels' sum reads 1/144 of the image mean's variance and
    the bound, (n - 1) s^2 / chi2_{0.90, n-1}, is the plan's. Where no rounds follow, from the 8
    image means (7 degrees of freedom) alone: their 90% upper bound (MEANS_UCB, 2.5x the variance
    on average), their median-unbiased variance by default (1.10x the estimate: ``furnace
    bench``'s prediction)."""
    from harness.suite.plan import MEANS_LCB, MEANS_UCB, chi2_isf, chi2_ppf, pilot_variance
    rng = np.random.default_rng(11)
    n, spp, side, v = 8, 8, 12, 2.0
    means = 1.0 + rng.normal(size=(n, side, side, 1)) * math.sqrt(v / spp) * np.ones((1, 1, 1, 3))
    pilot = type("P", (), {"means": means, "spp": spp, "variances": None, "seconds": np.full(n, 0.01),
                           "skewness": None})()
    ref = type("R", (), {"value": np.full((side, side, 3), 1.0 / side ** 2), "mask": np.ones((side, side), bool)})()
    true = v * side ** 2                      # the image total's per-sample variance (relative units: reference 1)
    assert abs(pilot_variance(pilot, ref, independent_pixels=True) / true - 1) < 0.10
    g = (means.sum(axis=(1, 2)) - 1.0).mean(axis=1)          # the image-mean statistic per batch
    ucb = float(np.var(g, ddof=1) * spp) * (n - 1) / float(chi2_ppf(MEANS_UCB, n - 1))
    assert pilot_variance(pilot, ref, quantile=MEANS_UCB) == pytest.approx(ucb, rel=1e-9)
    median = float(np.var(g, ddof=1) * spp) * (n - 1) / float(chi2_ppf(0.5, n - 1))
    assert pilot_variance(pilot, ref) == pytest.approx(median, rel=1e-9)
    assert 2.2 < ucb / median < 2.3
    assert abs(pilot_variance(pilot, ref, quantile=None) / true - 1) < 0.10
    lcb = float(np.var(g, ddof=1) * spp) * (n - 1) / float(chi2_isf(MEANS_LCB, n - 1))
    assert lcb < pilot_variance(pilot, ref, quantile=None)
    assert 0.55 < lcb / float(np.var(g, ddof=1) * spp) < 0.6
    # one factor per batch shared by every pixel: the pixels spread as if independent of it
    shared = np.broadcast_to(1.0 + rng.normal(size=(n, 1, 1, 1)) * math.sqrt(v / spp), means.shape).copy()
    pilot.means = shared
    g = (shared.sum(axis=(1, 2)) - 1.0).mean(axis=1)
    lcb = float(np.var(g, ddof=1) * spp) * (n - 1) / float(chi2_isf(MEANS_LCB, n - 1))
    assert pilot_variance(pilot, ref, quantile=None) == pytest.approx(lcb, rel=1e-9)
    assert pilot_variance(pilot, ref, independent_pixels=True) < lcb


def test_an_undeclared_images_only_renderer_is_planned_low_its_rounds_capped_at_the_bound():
    """A renderer that reports images only and does not declare independent pixels (a ``cmd:``
    renderer without the flag), its cost counted in samples: each run draws its 8-batch pilot,
    plans from its pixels' spread guarded by the image means (MEANS_LCB; one pixel here, so the
    pixel's spread is the image means' own, 7 dof), its planned batches sized for their spread's
    3% lower quantile (FIRST_STAGE_QUANTILE), renders, and adds the suite's precision round
    (Stein's: sized from the planned batches' spread on their dof, run.batches_needed) up to the
    bound's cap (EXTEND_MAX x the samples the 90% bound would plan), then tests with that spread
    on those dof. Over 2000 runs: samples per verdict median below 1.2x n* (1.14x here; 1.15x with
    the image means read low at chi2_{0.85, 7}, the rule before; at the bound, 2.79x, which this
    fails); a bias at the target rejected at the Holm threshold in >= 97% of 1000 runs (99.2%); the
    detectable bias left above the target (INCONCLUSIVE) in at most 0.6% of correct runs (0.2%
    here; a cap of EXTEND_MAX x the low plan's own, planted, leaves 7.2%); and a correct case
    rejected at a = 0.05 in at most 5% of 4000 runs plus three binomial sd (4.98% here, 5.0% +-
    0.34% expected; a rule that reads the mean breaks the bound: 25.9%)."""
    from harness.stats.distributions import norm_isf, t_sf
    var, target = 0.05, 0.01            # (n* = 18,000 samples: within the quick profile's cap at the bound too)
    case = Case("open-furnace-diffuse", "cmd:true {output}", ("unbiased",), 1)
    assert not case.spec.independent_pixels and not case.spec.adapter.capabilities.moments
    rng = np.random.default_rng(21)

    def se(g, B0):                      # Stein's: the planned batches' spread, over all the batches
        return g[:B0].std(ddof=1) / math.sqrt(len(g))

    def rejects(g, B0, a):
        return 2 * float(t_sf(abs(g.mean() / se(g, B0)), B0 - 1)) <= a

    def runs(n, a, bias=0.0, bounded=False, own_cap=False, peek=False):
        out = []
        for _ in range(n):
            p = plan_case(case, _Pilot(var, n=8, rng=rng, moments=False), None, _Ref(), PROFILES["quick"], a, target, bounded=bounded)
            assert not p.capped
            if own_cap:
                p = replace(p, extend=EXTEND_MAX)
            sd = math.sqrt(var / p.spp)

            def draw(k):
                return bias + rng.normal(0, sd, k)
            g = draw(p.batches)
            if not peek:                # the suite's round (run.batches_needed): from the planned batches' spread
                out.append((_precision(g, draw, p, a, target, stein=True), len(g), p.spp))
                continue
            while not rejects(g, len(g), a) and len(g) < p.most_batches:    # more batches while the test
                g = np.concatenate([g, draw(max(1, p.batches // 2))])      # does not reject: reads the mean
            out.append((g, len(g), p.spp))
        return out

    a = 0.01 / 50
    k = float(norm_isf(a / 2) + norm_isf(0.01))
    n_star = k * k * var / target ** 2

    def used(rs):
        return float(np.median([len(g) * spp / n_star for g, _, spp in rs]))

    def unreached(rs):
        return float(np.mean([detectable_bias(se(g, B0), B0 - 1, a) > target for g, B0, _ in rs]))
    rs = runs(2000, a)
    assert used(rs) < 1.2, used(rs)
    assert unreached(rs) <= 0.006, unreached(rs)
    assert used(runs(200, a, bounded=True)) > 2.0            # the bound's plan: its margin in every case
    assert unreached(runs(2000, a, own_cap=True)) > 0.008    # the cap of the low plan's own batches
    power = np.mean([rejects(g, B0, a) for g, B0, _ in runs(1000, a, bias=target)])
    assert power >= 0.97, power
    a = 0.05
    bound = a + 3 * math.sqrt(a * (1 - a) / 4000)
    fp = np.mean([rejects(g, B0, a) for g, B0, _ in runs(4000, a)])
    assert fp <= bound, fp
    assert np.mean([rejects(g, B0, a) for g, B0, _ in runs(4000, a, peek=True)]) > bound


def _replanned(rng, plan, var, a, target, bias=0.0, peek=False):
    """Per-batch image-mean errors of a case run as the suite runs it from a plan: the first look's
    batches, the re-plan from spread_variance, the rest, then the precision rounds. ``peek``: a
    re-plan that reads the mean too (it stops at the first look where the test already rejects),
    the kind of rule that breaks the level."""
    from harness.suite.plan import look_batches, replan_batches, spread_variance
    ref = type("R", (), {"value": np.ones((8, 8, 3)), "mask": np.ones((8, 8), bool)})()
    pix = _pixels(rng, look_batches(plan.batches)[0], plan.spp, var, bias=bias)
    g = pix.mean(axis=(1, 2, 3))
    if peek and peek(g):
        return g
    v = spread_variance(_Stack(pix, plan.spp), ref)
    n = replan_batches(v, plan.spp, len(g), 12, EXTEND_MAX * plan.batches, a, target) or plan.batches

    def draw(k):
        return _pixels(rng, k, plan.spp, var, bias=bias).mean(axis=(1, 2, 3))
    return _precision(np.concatenate([g, draw(n - len(g))]), draw, plan, a, target)


def test_the_first_looks_replan_keeps_the_level_the_power_and_returns_the_pilots_margin():
    """A plan from a pilot that overestimated the variance 1.65x (what eight batch means give at
    their 75% bound, on average) renders 1.8x the information limit; re-planned at the
    first look from each pixel's spread, its median over 100 runs is within 1.3x (measured: 1.22x;
    the plan from the true variance, 1.16x: the t quantiles at 64 batches and the spread's
    scatter; from a 2.5x overestimate, 1.30x: its spp is set and fewer batches cost t
    quantiles). The t test after the re-plan keeps its level (a correct case rejects at a = 0.05
    in at most 5% of 2000 runs, plus three binomial sd) and its power (a bias at the target is
    rejected at the Holm threshold in >= 97% of 400 runs); the level test has teeth: a re-plan
    that also reads the mean breaks it. (A re-plan from the image
    mean's own spread would be liberal too, 1.2-1.4x at a = 1e-3 in a simulation of the rule:
    stopping where the spread happens to be small; too small an excess to show here.)"""
    from harness.stats.distributions import chi2_ppf, norm_isf, t_sf
    over = 7 / float(chi2_ppf(0.25, 7))                # eight pilot batch means' 75% bound, on average: 1.65x
    img, target = 0.005, 0.01                          # the image mean's per-sample variance
    var = img * 64                                     # each pixel's (8 x 8 independent pixels)
    case = Case("open-furnace-diffuse", "reference:light", ("unbiased",), 1)
    rng = np.random.default_rng(12)

    def rejects(g, a):
        t = g.mean() / (g.std(ddof=1) / math.sqrt(len(g)))
        return 2 * float(t_sf(abs(t), len(g) - 1)) <= a
    a = 0.01 / 50
    p = plan_case(case, _Pilot(over * img), None, _Ref(), PROFILES["quick"], a, target)
    k = float(norm_isf(a / 2) + norm_isf(0.01))
    n_star = k * k * img / target ** 2
    assert p.batches * p.spp > 1.6 * n_star
    used = [len(_replanned(rng, p, var, a, target)) * p.spp / n_star for _ in range(100)]
    assert np.median(used) < 1.3, np.median(used)
    power = np.mean([rejects(_replanned(rng, p, var, a, target, bias=target), a) for _ in range(400)])
    assert power >= 0.97, power
    a = 0.05
    p = plan_case(case, _Pilot(over * img), None, _Ref(), PROFILES["quick"], a, target)
    bound = a + 3 * math.sqrt(a * (1 - a) / 2000)
    fp = np.mean([rejects(_replanned(rng, p, var, a, target), a) for _ in range(2000)])
    assert fp <= bound, fp
    peeked = np.mean([rejects(_replanned(rng, p, var, a, target, peek=lambda g: rejects(g, a)), a)
                      for _ in range(2000)])
    assert peeked > bound, peeked


class _MomentStack:
    """First main batches of a side x side image of independent pixels whose samples are normal
    (per-sample variance ``var`` per pixel, the channels of a sample equal), drawn as their
    sufficient statistics: each batch's pixel means and, where the renderer reports moments, each
    batch's within-batch variances (independent of the means for normal samples), ``understate``
    times the true one (a renderer whose samples are correlated within a batch reports too small
    a one)."""

    def __init__(self, rng, n, spp, var, side, bias=0.0, moments=True, understate=1.0):
        shape = (n, side, side, 1)
        self.spp = spp
        self.means = np.broadcast_to(1.0 + bias + rng.normal(0, math.sqrt(var / spp), shape), (n, side, side, 3))
        w = var * understate * rng.chisquare(spp - 1, shape) / (spp - 1)
        self.variances = np.broadcast_to(w, (n, side, side, 3)) if moments else None


def test_the_first_look_reads_a_renderers_moments_where_it_has_them():
    """For a renderer that reports moments, the first look's re-plan reads its variance from them
    (look_variance): each pixel's thousands of samples, where its spread over the look's batches
    has B - 1 dof a pixel. On a 2 x 2 image (few pixels carry the variance, as in
    sphere-light-plane / light) the re-plan from the spread scatters: samples / n* at its 90th
    percentile 1.58x over 300 runs (measured), against 1.17x from the moments (the pilot's plan
    alone, 1.10x). For normal samples a batch's variance is independent of every mean, so the
    test's level holds (measured here 5.15% at a = 0.05 over 2000 runs, the bound 6.46%; a
    separate simulation of 1000 runs each, 4.6% from the moments and 5.8% from the spread:
    stopping where the spread the test divides by is small) and its power (>= 97% of 400 runs at
    Holm's threshold; measured 99.0%). With lognormal samples (skewness 6.2) that simulation
    measured 5.0% for both the moments' re-plan and the plan without one. The level test has
    teeth: a re-plan that reads the mean breaks it (8.55%). Moments that understate the spread 2x
    are caught by the pixels' lower bound (LOOK_GUARD; their median read 0.895x the truth)."""
    from harness.stats.distributions import norm_isf
    from harness.suite.plan import (LOOK_GUARD, _moments_variance, chi2_ratio, look_batches, look_variance,
                                    pixel_dof, replan_batches)
    side, var, target = 2, 0.3, 0.01
    img = var / side ** 2                               # the image-mean statistic's per-sample variance
    ref = type("R", (), {"value": np.ones((side, side, 3)), "mask": np.ones((side, side), bool)})()
    case = Case("open-furnace-diffuse", "reference:light", ("unbiased",), 1)
    rng = np.random.default_rng(21)

    plans = {}

    def run(a, bias=0.0, moments=True, peek=None):
        p = plans.get(a) or plans.setdefault(a, plan_case(case, _Pilot(img), None, _Ref(), PROFILES["quick"], a, target))
        first = _MomentStack(rng, look_batches(p.batches)[0], p.spp, var, side, bias, moments)
        if peek is not None and peek(first):
            return first.means, p.spp
        v, mom = look_variance(first, ref)
        n = replan_batches(v, p.spp, first.means.shape[0], 12, EXTEND_MAX * p.batches, a, target,
                           pixel_dof(first, ref), mom) or p.batches
        rest = _MomentStack(rng, n - first.means.shape[0], p.spp, var, side, bias, moments)
        return np.concatenate([first.means, rest.means]), p.spp

    def rejects(means, a):
        return checks.global_mean_test(means, ref.value, ref.mask, a, independent_pixels=True).p_value <= a
    a = 0.01 / 50
    k = float(norm_isf(a / 2) + norm_isf(0.01))
    n_star = k * k * img / target ** 2

    def used(moments):
        return [len(m) * spp / n_star for m, spp in (run(a, moments=moments) for _ in range(300))]
    assert np.percentile(used(True), 90) < 1.25
    assert np.percentile(used(False), 90) > 1.4                    # from the spread (no moments)
    assert np.mean([rejects(run(a, bias=target)[0], a) for _ in range(400)]) >= 0.97
    a = 0.05
    bound = a + 3 * math.sqrt(a * (1 - a) / 2000)
    assert np.mean([rejects(run(a)[0], a) for _ in range(2000)]) <= bound
    assert np.mean([rejects(run(a, peek=lambda s: rejects(s.means, a))[0], a) for _ in range(2000)]) > bound
    # the guard: on an 8 x 8 image, moments that understate the spread 2x read the pixels' 99% lower
    # bound, on average 1 / chi2_ratio(0.01, 15 x 64) = 0.90x the truth (its median over 50 looks
    # scatters by ~1%); right moments read as they are
    ref = type("R", (), {"value": np.ones((8, 8, 3)), "mask": np.ones((8, 8), bool)})()
    low = [look_variance(_MomentStack(rng, 16, 64, var, 8, understate=0.5), ref)[0] / (var / 64) for _ in range(50)]
    assert np.median(low) * chi2_ratio(LOOK_GUARD, 15 * 64) == pytest.approx(1.0, abs=0.03), np.median(low)
    right = _MomentStack(rng, 16, 64, var, 8)
    assert look_variance(right, ref) == (_moments_variance(right, ref), True)


def test_the_formats_rounding_floor_is_credited_only_where_it_turns_the_rejection():
    """A float32 renderer's images carry a rounding floor (FORMAT_FLOOR_ROUNDOFFS unit roundoffs,
    2.4e-7 relative): a bias test that rejects only because of a bias at that level is not evidence
    of one (a PASS, saying so). But a rejection the floor does not turn is the test's own: `cmd:`
    seed 10, sphere-light-plane, a planted +1% measured +0.80% (t = 3.72 on 23 dof, the plain t's
    p = 1.1e-3 just above Holm's threshold, its skewness-corrected p 1.8e-6 below it) was called
    "within the rounding floor ... not evidence of a bias", because the floor test read the plain t
    where the row had rejected by the corrected one: 33,000 times the floor."""
    from harness.stats.result import CheckResult
    from harness.suite.verdict import _promise
    a, floor = 0.0011, checks.FORMAT_FLOOR_ROUNDOFFS * 2.0 ** -24

    def row(bias, se, p):
        extra = {"format_floor": floor, "normality": {"p": 1.0}, "pixels": 0}
        c = CheckResult("image-mean", bias / se, p, a, False, f"bias {bias:+.3g}", bias=bias, se=se, dof=23,
                        bias_unit="relative", extra=extra)
        return _promise(Row("c", c, status="FAIL", spp=680, batches=24), a, Settings())
    big = row(0.00797, 0.00214, 1.84e-6)
    assert big.status == "FAIL" and "rounding floor" not in big.check.message, (big.status, big.check.message)
    # a bias of a few roundoffs, resolved by a tiny spread: the floor turns it
    tiny = row(2.0e-7, 2.0e-8, 1e-12)
    assert tiny.status == "PASS" and "rounding floor" in tiny.check.message, (tiny.status, tiny.check.message)
    # beyond the floor by many standard errors: still a FAIL
    assert row(3.0e-6, 2.0e-8, 1e-30).status == "FAIL"


def test_a_rejection_withheld_for_its_shape_keeps_its_case_running():
    """An interim look ends a case where a row FAILs, but not while a bias test's rejection is
    withheld because its batch means are far from normal: stopped there, that row would stay
    INCONCLUSIVE however large its bias (a clamped LuxCore at -89%, p = 2.3e-32, its per-pixel
    tests FAILing at 12 batches where the sign test's least p is 4.9e-4)."""
    from harness.stats.result import CheckResult
    from harness.suite.rows import Row
    from harness.suite.run import _stops
    from harness.suite.verdict import _promise

    def row(name, status, **kw):
        return Row("c", CheckResult(name, 1.0, 1e-30, 0.01, status != "FAIL", ""), status=status, **kw)
    extra = {"normality": {"p": 1e-9, "skewness": 3.1, "skewness_se": 0.6, "kurtosis": 9.0, "kurtosis_se": 1.2,
                           "batches": 400}}
    mean = Row("c", CheckResult("image-mean", -30.0, 2.3e-32, 0.01, False, "bias -0.89", bias=-0.89, se=0.03,
                                dof=11, bias_unit="relative", extra=extra), status="FAIL", spp=4, batches=12)
    held = _promise(mean, 1e-9, Settings())
    assert held.status == "INCONCLUSIVE" and held.withheld and "not near-normal" in held.reason
    pixels = row("pixels-chi2", "FAIL")
    assert not _stops([held, pixels], Settings())                 # the case renders on
    assert _stops([replace(held, withheld=False), pixels], Settings())
    assert _stops([pixels, row("image-mean", "PASS")], Settings())
    assert not _stops([row("image-mean", "INCONCLUSIVE"), row("pixels-chi2", "PASS")], Settings())


def _pooled_rounds(rng, B0, sd_px, a, target, bias=0.0, side=8):
    """A case whose pixels are independent (side x side grey pixels, each batch mean normal with
    sd ``sd_px``), tested by the pooled image-mean test, with the precision rounds' rule as run.py
    applies it (the row's se and dof per batch); returns the final row's check and batch count."""
    def draw(n):
        return np.repeat(1.0 + bias + sd_px * rng.normal(size=(n, side, side, 1)), 3, axis=-1)
    ref, mask = np.ones((side, side, 3)), np.ones((side, side), bool)
    m = draw(B0)
    from harness.suite.run import PRECISION_ROUNDS
    for _ in range(PRECISION_ROUNDS + 1):
        r = checks.global_mean_test(m, ref, mask, a, independent_pixels=True)
        B = len(m)
        per_batch = r.dof / (B - 1) if r.assumes_independent_pixels else 1.0
        n = batches_to_reach(r.se * math.sqrt(B), B, a, target, EXTEND_MAX * B0, per_batch)
        n = EXTEND_MAX * B0 if n is None else n
        if n <= B:
            return r, B
        m = np.concatenate([m, draw(n - B)])
    return r, len(m)


def test_pooled_precision_rounds_keep_the_level_and_the_power():
    """Where the bias test pools its spread over independent pixels, the precision rounds read the
    spread it divides by, but with P (B - 1) dof it hardly varies: a correct case rejects at a = 0.05
    in at most 5% of 2000 runs (plus three binomial sd), with 12 batches planned so that about half
    the runs add batches; a bias at the target rejects at the Holm threshold in >= 97% of 400 runs
    (the promise is 99%)."""
    rng = np.random.default_rng(21)
    side, B0, target = 8, 12, 0.01
    from harness.stats.distributions import norm_isf

    def sd_px(a):        # the expected final spread at B0 batches reaches the target (z quantiles)
        return target * math.sqrt(B0) * side / (float(norm_isf(a / 2)) + float(norm_isf(0.01)))
    a = 0.05
    runs = [_pooled_rounds(rng, B0, sd_px(a), a, target) for _ in range(2000)]
    assert sum(r.assumes_independent_pixels for r, _ in runs) > 0.95 * len(runs)
    grew = np.mean([B > B0 for _, B in runs])
    assert 0.2 < grew < 0.9, grew
    fp = np.mean([r.p_value <= a for r, _ in runs])
    assert fp <= a + 3 * math.sqrt(a * (1 - a) / 2000), fp
    a = 0.01 / 50
    power = np.mean([_pooled_rounds(rng, B0, sd_px(a), a, target, bias=target)[0].p_value <= a for _ in range(400)])
    assert power >= 0.97, power


def test_the_plans_chi2_quantile_is_the_exact_one_or_within_1e_4_of_it():
    """The pooled spread's planned quantile (plan.chi2_ratio): exact up to 200 dof, Wilson-Hilferty
    above, which the exact quantile confirms to 1e-4 at the dof pooled spreads have."""
    from harness.stats.distributions import chi2_isf
    from harness.suite.plan import chi2_ratio
    for dof in (11, 23, 127, 200):
        assert chi2_ratio(0.10, dof) == float(chi2_isf(0.10, dof)) / dof
    for dof in (201, 400, 1373.4, 5000):
        for q in (0.10, 0.01):
            assert chi2_ratio(q, dof) == pytest.approx(float(chi2_isf(q, dof)) / dof, rel=1e-4)


def test_batches_to_reach_finds_the_count_trying_each_in_turn_would():
    """The precision rounds' batch count is found by bisection over the counts tried (steps of
    n // 32): the same count as testing each in turn, at many spreads, thresholds, pooled dof and
    caps, including none (None) and the first (B)."""
    from harness.stats.power import t_isf
    from harness.suite.plan import POWER, _dof

    def in_turn(sd, B, a, target, most, per_batch):
        n = max(B, 2)
        while n <= most:
            dof = _dof(n, per_batch)
            if (t_isf(a / 2, dof) + t_isf(1 - POWER, dof)) * sd / math.sqrt(n) <= target:
                return n
            n += max(1, n // 32)
        return None

    rng = np.random.default_rng(7)
    seen = set()
    for _ in range(150):
        B = int(rng.choice([2, 8, 12, 24, 64]))
        a = float(10 ** rng.uniform(-5, -2))
        per_batch = float(rng.choice([1.0, 1.0, 37.5, 412.0]))
        most = int(B * rng.choice([1, 2, 4]))
        sd = float(10 ** rng.uniform(-3, -0.5))
        got = batches_to_reach(sd, B, a, 0.01, most, per_batch)
        assert got == in_turn(sd, B, a, 0.01, most, per_batch), (sd, B, a, most, per_batch)
        seen.add("none" if got is None else "first" if got == max(B, 2) else "later")
    assert seen == {"none", "first", "later"}


def test_a_low_first_stage_saves_samples_and_costs_batches(monkeypatch):
    """The price of FIRST_STAGE_QUANTILE, as its docstring states it: the planned batches are sized
    for their spread's 3% lower quantile, and Stein's round adds the rest at the plan's spp. Over
    2000 runs of one pilot, each with a true variance drawn as the pilot allows it ((n - 1) s^2 /
    chi2_{n-1}), the plan at 0.03 against one at the median of that spread (0.5, about its
    expectation): with samples the whole cost it takes 0.93x the seconds (both plans at 64
    batches); with a 0.5 s start-up per call and 1e-6 s a sample (a process that loads for each
    batch) it takes 1.71x, its round ending at more batches (both at 24 planned). (Reading the
    image means low at chi2_{0.85, 7}, the rule before, took 0.85x and 1.59x against its median.)
    Each batch count is chosen by the seconds of the whole case, the round's expected batches
    included: by its first stage's alone, the plan at 0.03 chose 24 batches where samples are the
    cost (their t quantiles 1.24x n*, against 1.08x at 64) and took 1.12x the seconds."""
    from types import SimpleNamespace

    import harness.suite.plan as P
    case = Case("open-furnace-diffuse", "cmd:true {output}", ("unbiased",), 1)
    a, target = 0.01 / 50, 0.01
    rng = np.random.default_rng(8)
    seconds, low = {}, P.FIRST_STAGE_QUANTILE
    for cost in ((0.0, 1e-4), (0.5, 1e-6)):
        pilot = _Pilot(0.05, n=8, rng=np.random.default_rng(0), moments=False)
        pilot.seconds = np.full(8, cost[0] + 8 * cost[1])
        timing = SimpleNamespace(seconds=cost[0] + 32 * cost[1], spp=32)
        ss = float(np.var(pilot.means[:, 0, 0, 0], ddof=1) * pilot.spp) * 7
        for q in (0.5, low):
            monkeypatch.setattr(P, "FIRST_STAGE_QUANTILE", q)
            p = plan_case(case, pilot, timing, _Ref(), PROFILES["quick"], a, target)
            assert p.first_stage_quantile == q
            ends = [len(_rounds(rng, p, ss / rng.chisquare(7), a, target, stein=True)) for _ in range(2000)]
            seconds[cost, q] = float(np.mean(ends)) * (cost[0] + p.spp * cost[1])       # (one pixel)
    assert seconds[(0.0, 1e-4), low] / seconds[(0.0, 1e-4), 0.5] < 0.97
    assert seconds[(0.5, 1e-6), low] / seconds[(0.5, 1e-6), 0.5] > 1.5


def test_a_plan_from_the_image_means_keeps_its_bounds_seconds_as_a_budgets_room():
    """A renderer that reports images only, undeclared, timed by its pilot and a timing batch: its
    plan (a first stage at FIRST_STAGE_QUANTILE from its one pixel's spread, which is its image
    means': 7 / chi2_{0.10, 7} = 2.47x less than their 90% bound) keeps the seconds of the plan that
    bound would make (``room_seconds``: between 0.8x and 1x the ratio of the two variances times
    its own predicted seconds, which count the round's expected batches: the calls' overhead is the
    difference; 1.98x here), and a budget's predicted seconds for it are those
    (``_Run.predicted_seconds(room=True)``); without ``room`` they are the plan's own."""
    from types import SimpleNamespace

    from harness.suite.plan import FIRST_STAGE_QUANTILE, MEANS_UCB, chi2_ppf
    from harness.suite.run import _Run
    case = Case("open-furnace-diffuse", "cmd:true {output}", ("unbiased",), 1)
    rng = np.random.default_rng(4)
    pilot = _Pilot(0.05, n=8, rng=rng, moments=False)
    pilot.seconds = np.full(8, 0.011)                     # 0.01 s a call, 1e-4 s a sample (8 spp, 1 pixel)
    timing = SimpleNamespace(seconds=0.0132, spp=32)      # 4x the pilot's spp: 0.01 + 32e-4
    p = plan_case(case, pilot, timing, _Ref(), PROFILES["quick"], 0.01 / 50, 0.01)
    b = plan_case(case, pilot, timing, _Ref(), PROFILES["quick"], 0.01 / 50, 0.01, bounded=True)
    assert b.room_seconds is None and p.room_seconds == pytest.approx(b.seconds, rel=1e-12)
    ratio = b.variance / p.variance
    assert ratio == pytest.approx(7 / float(chi2_ppf(MEANS_UCB, 7)), rel=1e-9)      # (one pixel: its spread is the means')
    assert p.first_stage_quantile == FIRST_STAGE_QUANTILE and 0.8 * ratio < p.room_seconds / p.seconds <= ratio, (p, b)
    run = SimpleNamespace(plans={case.key: p})
    assert _Run.predicted_seconds(run, case, room=True) == pytest.approx(p.room_seconds, rel=1e-12)
    assert _Run.predicted_seconds(run, case) == pytest.approx(p.seconds, rel=1e-12)
