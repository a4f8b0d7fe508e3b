"""A bias test whose batch means are far from normal (the t test's calibration in doubt) is
INCONCLUSIVE, unless the data leave no doubt: every batch lies beyond the closed form on one side
(the sign test, which assumes nothing of their shape, rejects at Holm's threshold) and the
nearest one lies farther from it than their own range. Shown on a planted clamp (a -72% bias that
was INCONCLUSIVE before), and on correct renderers with heavy tails, which it never FAILs."""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.stats import checks
from harness.suite import Settings
from harness.suite.verdict import Row, decide

sys.path.insert(0, str(Path(__file__).parents[2] / "fixtures"))


def _row(g, side=4):
    """The image-mean row of per-batch relative errors g (reference 1)."""
    g = np.asarray(g, float)
    means = (1.0 + g)[:, None, None, None] * np.ones((len(g), side, side, 3))
    r = checks.global_mean_test(means, np.ones((side, side, 3)), np.ones((side, side), bool), 0.01)
    return Row("case", r, spp=1024, batches=len(g), key="k")


def _verdict(g, m=168):
    """The row decided as one of m statistical rows (the quick suite's family), alpha 0.01."""
    return decide([_row(g)], Settings(), m=m)[0]


def test_the_issues_clamp_is_a_fail_not_inconclusive():
    """-72.8% over 24 batches, right-skewed (two batches with a firefly: skewness about +4): the
    issue's case. Before this rule it was INCONCLUSIVE ("needs ~970 batches")."""
    rng = np.random.default_rng(1)
    g = -0.728 + 1e-4 * np.r_[rng.normal(0.0, 1.0, 22), 15.0, 40.0]
    r = _verdict(g)
    assert r.check.extra["normality"]["p"] <= checks.NORMALITY_ALPHA          # the t test is in doubt ...
    assert r.status == "FAIL", r.reason
    assert "all 24 lie below the closed form" in r.check.message and "sign test p = 1.2e-07" in r.check.message
    # the same batches, but spread over more than a quarter of their distance to the answer: no
    g2 = g.copy()
    g2[-1] = -0.728 + 0.2
    assert _verdict(g2).status == "INCONCLUSIVE"


def test_a_skewed_correct_sample_that_straddles_the_answer_stays_inconclusive():
    """The same shape of batch means, but one of them above the closed form: the sign test cannot
    say more than the t test, so the row stays INCONCLUSIVE with what it would need."""
    rng = np.random.default_rng(2)
    g = np.r_[-0.05 + 1e-3 * rng.normal(size=23), 0.02]
    r = _verdict(g)
    assert r.check.p_value < 1e-8 and r.check.extra["normality"]["p"] <= checks.NORMALITY_ALPHA
    if r.status != "INCONCLUSIVE":
        pytest.fail(f"{r.status}: {r.check.message}")
    assert "needs ~" in r.reason and "x the spp per batch" in r.reason


def test_sign_test_p_is_the_exact_binomial_tail():
    assert checks.sign_test_p(24, 24) == pytest.approx(2 / 2 ** 24)        # 1.19e-7, the issue's number
    assert checks.sign_test_p(0, 24) == checks.sign_test_p(24, 24)
    assert checks.sign_test_p(12, 24) == 1.0
    assert checks.sign_test_p(18, 24) == pytest.approx(2 * sum(math.comb(24, i) for i in range(18, 25)) / 2 ** 24)


SKEWED = {
    # correct renderers' batch means (relative errors, mean 0): per-render lognormal factors and
    # batch means of Pareto-tailed samples, from mild to extreme
    "lognormal-0.3": lambda rng, B: np.exp(rng.normal(-0.045, 0.3, B)) - 1,
    "lognormal-1": lambda rng, B: np.exp(rng.normal(-0.5, 1.0, B)) - 1,
    "lognormal-2": lambda rng, B: np.exp(rng.normal(-2.0, 2.0, B)) - 1,
    "pareto-1.5-x100": lambda rng, B: (rng.pareto(1.5, (B, 100)) + 1).mean(1) / 3.0 - 1,
    "pareto-1.2-x1000": lambda rng, B: (rng.pareto(1.2, (B, 1000)) + 1).mean(1) / 6.0 - 1,
}


def _false_fails(gen, runs, seed, B=24):
    """Of ``runs`` correct runs: (FAIL by the shape-free rule, FAIL at all)."""
    rng = np.random.default_rng(seed)
    shape_free = fail = 0
    for _ in range(runs):
        r = _verdict(gen(rng, B))
        fail += r.status == "FAIL"
        shape_free += r.status == "FAIL" and "whatever their shape" in r.check.message
    return shape_free, fail


@pytest.mark.parametrize("name", SKEWED)
def test_correct_skewed_batch_means_are_never_failed_by_the_shape_free_rule(name):
    shape_free, _ = _false_fails(SKEWED[name], 1000, seed=7)
    assert shape_free == 0


@pytest.mark.slow
@pytest.mark.parametrize("name", SKEWED)
def test_correct_skewed_batch_means_are_never_failed_by_the_shape_free_rule_over_20000_runs(name):
    shape_free, fail = _false_fails(SKEWED[name], 20_000, seed=11)
    print(f"{name}: {shape_free} shape-free FAILs, {fail} FAILs in all, of 20000")
    assert shape_free == 0


def test_a_planted_clamp_fails_end_to_end(tmp_path):
    """A renderer whose clamp removes most of the closed furnace's energy (fixtures/planted.py:
    -72%, fireflies making its batch means right-skewed) FAILs; the same renderer without the
    clamp and the fireflies passes."""
    import furnace
    import planted
    bad = furnace.validate(planted.clamped_furnace, ["closed-furnace-0.9"], store=tmp_path, diagnostics=False)
    row = next(r for r in bad.rows if r.check.name == "image-mean")
    assert row.status == "FAIL" and row.check.bias < -0.7, (row.status, row.reason, row.check.message)

    def unclamped(scene, spp, seed):
        return planted.clamped_furnace(scene, spp, seed, clamp=math.inf, firefly=0.0)
    ok = furnace.validate(unclamped, ["closed-furnace-0.9"], store=tmp_path, diagnostics=False)
    assert ok.passed, ok.summary()
