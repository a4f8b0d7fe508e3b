"""The consistency verdict: the ladder's fit on synthetic biases of a known form, and the four
verdicts on planted closed-furnace samplers whose bias at every N is known exactly
(tests/fixtures/planted.py): a clamp decaying as N^-1/2 (CONSISTENT, rate 1/2), a start-up bias
as 1/N (CONSISTENT, rate 1), a fixed clamp (INCONSISTENT) and no defect (UNBIASED). The slow
tests count the verdicts over 20 seeds each (benchmarks/consistency_rates.py counts more)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import furnace
from harness.stats import checks
from harness.stats.checks.consistency import RATE_MIN
from harness.suite import Settings
from harness.suite.rows import Row
from harness.suite.verdict import decide

sys.path.insert(0, str(Path(__file__).parents[2] / "fixtures"))
import planted  # noqa: E402


def _ladder(bias_at, *, B=32, sd=0.01, top=1024, rungs=4, seed=0, H=4):
    """Synthetic batch means: a flat reference of 1 and every rung's B batch means at
    1 + bias_at(N) + noise of per-sample relative sd ``sd`` * sqrt(top / N)... scaled per rung."""
    rng = np.random.default_rng(seed)
    ref = np.ones((H, H, 3))
    mask = np.ones((H, H), bool)
    levels = []
    for k in range(rungs):
        n = top // 4 ** (rungs - 1 - k)
        se_batch = sd * math.sqrt(top / n)
        g = 1 + bias_at(n) + rng.normal(0, se_batch, B)
        levels.append((n, np.broadcast_to(g[:, None, None, None], (B, H, H, 3)).copy()))
    return levels, ref, mask


def _verdict(res, alpha=0.01, target=0.01):
    row = Row("case", res, spp=1024, batches=32)
    return decide([row], Settings(alpha=alpha, target_bias=target))[0]


@pytest.mark.parametrize("rate,amplitude", [(0.5, 0.5), (1.0, 5.0), (2.0, 50.0)])
def test_the_fit_recovers_a_known_rate(rate, amplitude):
    """(Each bias seen at three rungs at least: -amplitude N^-rate from N = 16 to 1024.)"""
    levels, ref, mask = _ladder(lambda n: -amplitude * n ** -rate, sd=0.0001)
    res = checks.consistency_test(levels, ref, mask, 0.01, target=0.01)
    x = res.extra
    assert x["rate_range"][0] <= rate <= x["rate_range"][1]
    assert abs(x["rate"] - rate) < 0.1
    assert res.ci[0] <= 0.0 <= res.ci[1]          # (over the allowed rates: c0 moves with a)


def test_a_bias_that_stays_is_inconsistent_and_one_that_falls_is_not():
    stays, ref, mask = _ladder(lambda n: 0.03, sd=0.001)
    falls, _, _ = _ladder(lambda n: 0.5 * n ** -0.5, sd=0.001)
    r_stays = _verdict(checks.consistency_test(stays, ref, mask, 0.01, target=0.01))
    r_falls = _verdict(checks.consistency_test(falls, ref, mask, 0.01, target=0.01))
    assert r_stays.status == "FAIL" and r_stays.check.extra["verdict"] == "INCONSISTENT"
    assert r_stays.check.message.startswith("INCONSISTENT")
    assert r_falls.status == "PASS" and r_falls.check.extra["verdict"] == "CONSISTENT"


def test_no_bias_is_unbiased_and_too_few_samples_inconclusive():
    flat, ref, mask = _ladder(lambda n: 0.0, sd=0.0005)
    r = _verdict(checks.consistency_test(flat, ref, mask, 0.01, target=0.01))
    assert (r.status, r.check.extra["verdict"]) == ("PASS", "UNBIASED")
    noisy, _, _ = _ladder(lambda n: 0.0, sd=0.02)
    r = _verdict(checks.consistency_test(noisy, ref, mask, 0.01, target=0.01))
    assert (r.status, r.check.extra["verdict"]) == ("INCONCLUSIVE", "INCONCLUSIVE")
    assert r.needs_spp and r.needs_spp > 1024


def test_a_slow_decay_is_not_called_consistent_on_a_short_ladder():
    """A bias falling as N^-0.1 (slower than RATE_MIN) from 5%: over 64x it shrinks to 3.3%; the
    ladder cannot tell it from one that stays, so it must not be CONSISTENT."""
    assert RATE_MIN > 0.1
    levels, ref, mask = _ladder(lambda n: 0.05 * (n / 16) ** -0.1, sd=0.0005)
    r = _verdict(checks.consistency_test(levels, ref, mask, 0.01, target=0.01))
    assert r.check.extra["verdict"] != "CONSISTENT" and r.status != "PASS"


def test_fewer_than_four_rungs_is_a_skip():
    levels, ref, mask = _ladder(lambda n: 0.0, rungs=3)
    assert checks.consistency_test(levels, ref, mask, 0.01, target=0.01).skipped


def test_the_band_covers_the_fit():
    levels, ref, mask = _ladder(lambda n: -0.3 * n ** -0.5, sd=0.001)
    f = checks.consistency_test(levels, ref, mask, 0.01, target=0.01).extra["fit"]
    n = np.array(f["band"]["n"])
    mid = f["c0"] + f["c1"] * n ** -f["a"]
    assert np.all(np.array(f["band"]["lo"]) <= mid + 1e-12) and np.all(mid <= np.array(f["band"]["hi"]) + 1e-12)


EXPECTED = {"decaying_clamp": ("PASS", "CONSISTENT", 0.5), "startup_bias": ("PASS", "CONSISTENT", 1.0),
            "fixed_clamp": ("FAIL", "INCONSISTENT", None), "unbiased_furnace": ("PASS", "UNBIASED", None)}


def _judge(fixture, seed, tmp_path, scene="closed-furnace-0.9"):
    v = furnace.validate(getattr(planted, fixture), [scene], consistent=True, store=tmp_path, diagnostics=False,
                         seed=seed, workers=1)
    return next(r for r in v.verdict.rows if r.check.name == "consistency")


@pytest.mark.parametrize("fixture", list(EXPECTED))
def test_planted_samplers_get_their_verdicts(fixture, tmp_path):
    # seed 0, the runs' default. (It was 1 until the whole alpha went to one decision, 2026-12-17:
    # the trend test now runs at twice its former level, and seed 1 is the one of the slow test's 20
    # where the unbiased sampler shows a trend, p = 0.0076: CONSISTENT, a PASS. The rates over 20
    # seeds are the slow test's below.)
    status, word, rate = EXPECTED[fixture]
    r = _judge(fixture, 0, tmp_path)
    assert (r.status, r.check.extra["verdict"]) == (status, word), r.check.message
    if rate is not None:
        lo, hi = r.check.extra["rate_range"]
        assert lo <= rate <= hi, r.check.message


def test_the_same_samplers_fail_the_tests_of_one_n(tmp_path):
    """Judged as unbiased (no --consistent), the consistent samplers are biased at their N: the
    verdict of one N cannot say what the ladder says."""
    v = furnace.validate(planted.decaying_clamp, ["closed-furnace-0.9"], store=tmp_path, diagnostics=False, seed=1,
                         workers=1)
    assert any(r.status == "FAIL" and r.check.name == "image-mean" for r in v.verdict.rows)


@pytest.mark.slow
@pytest.mark.parametrize("fixture", list(EXPECTED))
def test_verdict_rates_over_20_seeds(fixture, tmp_path):
    """Over seeds 0..19: the expected verdict at least 19 times (the plan aims at 99% power), never
    the opposite status (an INCONSISTENT correct sampler, a PASS of the fixed clamp)."""
    status, word, rate = EXPECTED[fixture]
    got = [_judge(fixture, s, tmp_path / str(s)) for s in range(20)]
    words = [r.check.extra.get("verdict") for r in got]
    assert sum(w == word for w in words) >= 19, words
    opposite = "PASS" if status == "FAIL" else "FAIL"
    assert not any(r.status == opposite for r in got), words
    if rate is not None:
        rates = sorted(r.check.extra["rate"] for r in got if r.check.extra.get("verdict") == "CONSISTENT")
        assert abs(rates[len(rates) // 2] - rate) < 0.1


def test_an_exact_float32_ladder_is_not_evidence_and_a_bias_above_the_floor_is():
    """An exact estimator rendering float32 images: rungs at -5e-9 .. -1e-8 of the answer (what
    LuxCore's Metropolis sampler gives the mirror furnace) are within the format's rounding floor
    (4 x 2^-24) and UNBIASED, whatever their misfit; a constant -4e-6 (BIDIRVM's mirror furnace)
    is far above it and stays INCONSISTENT."""
    from dataclasses import replace
    floor = checks.FORMAT_FLOOR_ROUNDOFFS * 2.0 ** -24
    for offset, verdict in ((lambda n: -5e-9 - 1e-9 * (n % 3), "UNBIASED"), (lambda n: -4e-6, "INCONSISTENT")):
        lv, ref, mask = _ladder(offset, sd=1e-10)
        res = checks.consistency_test(lv, ref, mask, 0.01, target=0.01)
        r = _verdict(replace(res, extra={**res.extra, "format_floor": floor}))
        assert r.check.extra["verdict"] == verdict, r.check.message
    lv, ref, mask = _ladder(lambda n: -5e-9 - 1e-9 * (n % 3), sd=1e-10)
    res = checks.consistency_test(lv, ref, mask, 0.01, target=0.01)
    assert _verdict(res).check.extra["verdict"] != "UNBIASED"     # (float64 images: no floor to appeal to)
