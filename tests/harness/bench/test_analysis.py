"""The bench's arithmetic: time to error, error at a budget, the cost fit, the ranking's
paired test (false positives measured, a real difference found), theory's orderings."""
import math

import numpy as np
import pytest

from harness.bench.analysis import _at_budget, _fit_cost, _time_to, rank, theory_checks


def _curve(v, c, spps):
    """Points (seconds, relative RMSE) of an unbiased estimator with per-sample variance v and
    c seconds per spp: RMSE = sqrt(v / N), t = c N."""
    return [(c * n, math.sqrt(v / n)) for n in spps]


def test_time_to_error_interpolates_and_extrapolates_along_the_closed_form():
    v, c = 0.5, 1e-3
    curve = _curve(v, c, [4, 16, 64, 256])
    # the exact answer: N = v / e^2 samples, t = c v / e^2 = 1 / (efficiency e^2)
    for e, how in ((0.1, "interpolated"), (0.01, "extrapolated along N^-1/2")):
        t, got = _time_to(curve, e, None)
        assert got == how
        assert t == pytest.approx(c * v / e**2, rel=1e-9)
    t, how = _time_to(curve, 0.9, None)
    assert how.startswith("at most") and t == curve[0][0]
    assert _time_to(curve, 0.01, 0.02) == (None, "never: error floor")
    assert _time_to(curve, 0.01, -0.005)[1] == "extrapolated along N^-1/2"   # a floor below e does not stop it


def test_error_at_a_budget():
    v, c = 0.5, 1e-3
    curve = _curve(v, c, [4, 16, 64, 256])
    for b in (0.01, 0.1, 1.0):
        r, how = _at_budget(curve, b)
        assert r == pytest.approx(math.sqrt(v * c / b), rel=1e-9)
    assert _at_budget(curve, 1.0)[1] == "extrapolated along N^-1/2"
    assert _at_budget(curve, 1e-4)[0] is None


def test_cost_fit_recovers_overhead_and_cost_per_spp():
    spp = [4, 16, 64, 256]
    a, b = _fit_cost(spp, [0.02 + 3e-4 * n for n in spp])
    assert a == pytest.approx(0.02) and b == pytest.approx(3e-4)
    a, b = _fit_cost(spp, [1e-4 * n for n in spp])
    assert a == pytest.approx(0.0, abs=1e-12) and b == pytest.approx(1e-4)


def _row(name, log_rounds, v=1.0):
    le = np.asarray(log_rounds, float)
    return {"name": name, "renderer": f"reference:{name}", "scene": "s", "rounds": len(le),
            "variance": {"value": v, "exact": False},
            "efficiency": {"value": float(np.exp(le.mean())), "log_rounds": le.tolist()}}


def test_ranking_false_positive_rate_is_at_most_alpha_and_a_real_difference_is_found():
    """Two estimators with the same efficiency: the paired test calls them different in at most
    alpha of 400 simulated benches (binomial tail: P(X > 10 | p = 0.01) < 0.003). A 2x difference
    with the same noise is called in every one."""
    rng = np.random.default_rng(1)
    alpha, trials, R = 0.01, 400, 8
    false = 0
    found = 0
    for _ in range(trials):
        drift = rng.normal(0, 0.3, R)                     # the machine's speed: shared within a round
        a = 10 + drift + rng.normal(0, 0.1, R)
        b = 10 + drift + rng.normal(0, 0.1, R)
        c = 10 + math.log(2) + drift + rng.normal(0, 0.1, R)
        rk = rank([_row("a", a), _row("b", b)], alpha=alpha)
        false += rk["pairs"][0]["significant"]
        rk = rank([_row("a", a), _row("c", c)], alpha=alpha)
        found += rk["pairs"][0]["significant"] and rk["order"][0] == "c"
    assert false <= 10, false
    assert found == trials


def test_ranking_text_and_exact_estimators():
    rows = [_row("slow", [1.0] * 3 + [1.1] * 3), _row("fast", [5.0, 5.1, 5.0, 5.1, 5.0, 5.1])]
    ex = {"name": "exact", "renderer": "reference:exact", "scene": "s", "rounds": 6,
          "variance": {"value": 0.0, "exact": True}, "efficiency": {"value": math.inf, "log_rounds": None}}
    rk = rank(rows + [ex], alpha=0.01)
    assert rk["order"] == ["exact", "fast", "slow"]
    assert rk["text"] == "exact > fast > slow"


def _vrow(name, v_rounds, scene="open-furnace-diffuse"):
    v = np.asarray(v_rounds, float)
    return {"name": name, "renderer": f"reference:{name}", "scene": scene,
            "variance": {"value": float(v.mean()), "exact": bool(np.all(v < 1e-9)), "ci": None},
            "variance_rounds": v.tolist(), "theory_variance": None}


def test_theory_orderings_agree_contradict_or_stay_undecided():
    good = [_vrow("brdf", [0.0] * 6), _vrow("uniform", [0.13, 0.14, 0.135, 0.13, 0.14, 0.134])]
    res = {t["claim"]: t["result"] for t in theory_checks(good, alpha=0.01)}
    assert res["variance brdf < uniform"] == "agrees"
    # a deliberately wrong "cosine" sampler with more variance than uniform is caught
    bad = [_vrow("brdf", [0.30, 0.31, 0.29, 0.30, 0.31, 0.30]), good[1]]
    res = {t["claim"]: t["result"] for t in theory_checks(bad, alpha=0.01)}
    assert res["variance brdf < uniform"] == "contradicts"
    same = [_vrow("brdf", [0.13, 0.14, 0.135, 0.13, 0.14, 0.134]), good[1]]
    res = {t["claim"]: t["result"] for t in theory_checks(same, alpha=0.01)}
    assert res["variance brdf < uniform"] == "undecided"


def test_a_verdicts_predicted_cost_reads_an_independent_images_only_renderers_pixels():
    """The bench predicts a verdict's samples with the suite's plan. For a renderer that reports
    images only and declares its pixels independent (Mitsuba) that plan reads each pixel's spread
    over the top rung's batches (P (n - 1) degrees of freedom), as the suite's pilot does; the few
    batch means alone (3 here, 2 dof) would scatter it by chi2_2 / 2 and, at their bound, overstate
    it 9.5x on average. 20 synthetic traces of 3 batches of 12 x 12 independent normal pixels: each
    predicted B x spp within 1.35x of the one predicted from 400 batches."""
    from harness.batch import Batch
    from harness.bench.analysis import _time_to_verdict
    from harness.bench.measure import Trace
    from harness.renderers.spec import RendererSpec

    rng = np.random.default_rng(3)
    side, spp, sd = 12, 16, 0.3                       # each pixel's per-sample sd, relative to its value 1
    ref = type("R", (), {"value": np.ones((side, side, 3)), "mask": np.ones((side, side), bool)})()
    spec = RendererSpec.parse("mitsuba")
    assert spec.independent_pixels and not spec.adapter.capabilities.moments

    def trace(n):
        tr = Trace("sphere-light-plane", spec, ref=ref)
        tr.top = [Batch(mean=1.0 + rng.normal(0, sd / math.sqrt(spp), (side, side, 1)) * np.ones((1, 1, 3)),
                        spp=spp, seed=i, seconds=0.01) for i in range(n)]
        return tr

    def samples(tr):
        v = _time_to_verdict(tr, 0.0, 1e-6, 0.01, [0.01], False)["0.01"]
        return v["batches"] * v["spp"]
    truth = samples(trace(400))
    ratios = [samples(trace(3)) / truth for _ in range(20)]
    assert all(1 / 1.35 < r < 1.35 for r in ratios), ratios


def _trace_of(samples, ref_value):
    """A Trace whose top rung's rounds are the given per-sample values (rounds, N, H, W, 3)."""
    from types import SimpleNamespace

    from harness.batch import Batch
    from harness.bench.measure import Trace
    from harness.renderers.spec import RendererSpec
    tr = Trace("open-furnace-diffuse", RendererSpec.parse("reference:light"))
    tr.ref = SimpleNamespace(value=ref_value, mask=np.ones(ref_value.shape[:2], bool))
    for r, x in enumerate(samples):
        tr.top.append(Batch(mean=x.mean(0), spp=x.shape[0], seed=r, second_moment=(x * x).mean(0),
                            third_moment=(x ** 3).mean(0)))
    return tr


def _moments_floor(tr):
    """The bench's per-round moments floor of a trace, from the numbers ``measure`` keeps per round."""
    from harness.bench.analysis import _floor_moments
    from harness.bench.measure import relative_errors
    mse, _, var = zip(*(relative_errors(b, tr.ref) for b in tr.top))
    return _floor_moments(mse, var, tr.top[0].spp)


def test_the_moments_floor_is_the_mean_over_sample_pairs_of_the_errors_product():
    """Per round, e^2 - s^2 / N (s^2 the unbiased sample variance) is, per pixel, the mean over
    ordered pairs i != j of d_i d_j (d = relative error of a sample): its expectation is the
    pixel's squared bias, whatever the samples' distribution. Checked against that sum directly,
    on lognormal samples with a checkerboard bias."""
    rng = np.random.default_rng(3)
    ref = np.full((4, 4, 3), 2.0)
    sign = np.where(np.add.outer(np.arange(4), np.arange(4)) % 2 == 0, 1.0, -1.0)[None, None, :, :, None]
    x = ref * (1 + 0.05 * sign) * rng.lognormal(-0.5, 1.0, (3, 7, 4, 4, 3))   # 3 rounds of 7 spp
    got = _moments_floor(_trace_of(x, ref))
    d = x / ref - 1
    N = d.shape[1]
    pairs = (d.sum(1) ** 2 - (d * d).sum(1)) / (N * (N - 1))               # sum_{i != j} d_i d_j / (N (N - 1))
    assert got == pytest.approx(pairs.reshape(3, -1).mean(1), rel=1e-9, abs=1e-12)


def test_the_moments_floor_is_unbiased_where_the_two_rung_fit_is_not_needed():
    """Over many rounds of a heavy-tailed unbiased estimator the moments' floor averages to 0
    within its standard error, and with a +-3% checkerboard to 0.03^2; the variance without
    Bessel's N / (N - 1) (a planted error) leaves v / N^2 and is seen as a floor."""
    rng = np.random.default_rng(5)
    ref = np.full((8, 8, 3), 1.0)
    R, N = 400, 8
    x = rng.lognormal(-0.5, 1.0, (R, N, 8, 8, 3))                            # mean 1, relative variance e - 1
    f0 = _moments_floor(_trace_of(x, ref))
    se = f0.std(ddof=1) / math.sqrt(R)
    assert abs(f0.mean()) < 4 * se
    sign = np.where(np.add.outer(np.arange(8), np.arange(8)) % 2 == 0, 1.0, -1.0)[None, None, :, :, None]
    f1 = _moments_floor(_trace_of(x * (1 + 0.03 * sign), ref))
    assert f1.mean() == pytest.approx(0.03 ** 2, abs=4 * f1.std(ddof=1) / math.sqrt(R))
    # the planted error: the variance without Bessel's correction, E = v / N^2 = (e - 1) / 64
    d = x - 1
    wrong = ((d.mean(1) ** 2) - (d * d).mean(1) / N + d.mean(1) ** 2 / N).reshape(R, -1).mean(1)
    assert wrong.mean() > 0.5 * (math.e - 1) / N ** 2 and wrong.mean() > 4 * wrong.std(ddof=1) / math.sqrt(R)


def test_the_bias_test_is_the_suites_pooled_one_and_falls_back_to_the_rounds():
    """Over independent pixels the bench's bias test is the suite's image-mean test pooled over
    them (its p-value, exactly); where that test cannot run (no pixel with an exact answer) the
    t test over the rounds' errors, not a traceback."""
    from harness.batch import stack
    from harness.bench.analysis import _bias_test
    from harness.stats import checks
    rng = np.random.default_rng(2)
    ref = np.full((4, 4, 3), 1.0)
    tr = _trace_of(rng.lognormal(-0.5, 1.0, (6, 9, 4, 4, 3)), ref)
    rounds = [float(np.mean(b.mean / ref - 1)) for b in tr.top]
    got = _bias_test(tr, rounds, 0.99, False)
    want = checks.global_mean_test(stack(tr.top).means, ref, tr.ref.mask, 0.01, independent_pixels=True)
    assert got["test"] == "image mean, pooled over independent pixels" and got["p"] == want.p_value
    tr.ref.mask = np.zeros((4, 4), bool)
    assert _bias_test(tr, rounds, 0.99, False)["test"] == "t over rounds"
