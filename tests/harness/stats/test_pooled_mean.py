"""The image-mean test with its spread pooled over independent pixels (``independent_pixels``):
its level on normal and on skewed pixel samples, its fall-back where pixels are correlated, and
its power at the detectable bias it reports. Binomial bounds are 4 sd over the sets drawn."""
import math

import numpy as np
import pytest

from harness.stats import checks
from harness.stats.checks.mean import _tol_p
from harness.stats.power import detectable_bias

SHAPE = (12, 12)
REF = np.ones(SHAPE + (3,))
MASK = np.ones(SHAPE, bool)


def _images(rng, kind, B, spp, *, bias=0.0, factor=0.0):
    """B batch means of ``spp`` grey samples per pixel (mean 1); ``factor``: one normal factor of
    that spread per batch on every pixel (pixels correlated)."""
    size = (B, spp) + SHAPE + (1,)
    x = {"normal": lambda: rng.normal(1.0, 0.5, size),
         "lognormal": lambda: rng.lognormal(-0.5, 1.0, size)}[kind]()
    m = np.repeat(x.mean(1) * (1.0 + bias), 3, axis=-1)
    return m * (1.0 + factor * rng.normal(size=(B, 1, 1, 1))) if factor else m


def _rate(kind, B, spp, n, seed, **kw):
    rng = np.random.default_rng(seed)
    res = [checks.global_mean_test(_images(rng, kind, B, spp, **kw), REF, MASK, 0.01, independent_pixels=True)
           for _ in range(n)]
    return float(np.mean([r.p_value <= 0.01 for r in res])), res


@pytest.mark.parametrize("kind,B,spp", [("normal", 12, 8), ("lognormal", 12, 2), ("lognormal", 24, 2)])
def test_the_pooled_test_holds_its_level(kind, B, spp):
    """Independent pixels, normal or lognormal (skewness 6.2 per sample) samples: the rejection rate
    at alpha 1% is within 4 sd of it, the spread is pooled in nearly every set (the guard falls back
    in about 1%), with many more degrees of freedom than B - 1 (P (B - 1) at most: heavy-tailed
    pixels' spreads vary, so Welch-Satterthwaite counts fewer)."""
    n, a = 3000, 0.01
    rate, res = _rate(kind, B, spp, n, seed=3)
    assert abs(rate - a) <= 4 * math.sqrt(a * (1 - a) / n), rate
    pooled = [r for r in res if r.assumes_independent_pixels]
    assert len(pooled) >= 0.97 * n
    assert 10 * (B - 1) < np.median([r.dof for r in pooled]) <= SHAPE[0] * SHAPE[1] * (B - 1)
    assert all(r.dof == B - 1 for r in res if not r.assumes_independent_pixels)


def test_the_pooled_test_has_the_power_it_reports():
    """A bias equal to the detectable bias the test reports (at alpha 1%, 99% power) is rejected in
    at least 97% of the sets (99% expected); the same data without the pooled spread (B - 1 dof)
    would report one (t_{0.005, 11} + t_{0.01, 11}) / (z_{0.005} + z_{0.01}) = 1.19x larger."""
    rng = np.random.default_rng(5)
    probe = checks.global_mean_test(_images(rng, "normal", 12, 8), REF, MASK, 0.01, independent_pixels=True)
    det = probe.detectable_bias
    plain = detectable_bias(probe.se, 11, 0.01)
    assert plain > 1.15 * det
    rate, _ = _rate("normal", 12, 8, 400, seed=6, bias=det)
    assert rate >= 0.97, rate


def test_correlated_pixels_fall_back_to_the_image_means():
    """One random factor per batch on every pixel (spread 2%, 1.8x the pixels' own variance of the
    image mean): the pixels' spread misses it. The pooled test without its guard (Welch-Satterthwaite
    dof) rejects in ~12% of the sets at alpha 1%; with the guard it falls back to the image means
    in most sets and says so, and its rate stays far below that."""
    n, a = 2000, 0.01
    rate, res = _rate("normal", 24, 8, n, seed=7, factor=0.02)
    rng = np.random.default_rng(7)
    unguarded = []
    for _ in range(n):
        m = _images(rng, "normal", 24, 8, factor=0.02)
        s2, nu, _ = checks.pooled_spread(m, REF, MASK)
        g, _, _ = checks.per_batch_relative(m, REF, MASK)
        unguarded.append(_tol_p(g.mean(), math.sqrt(s2 / 24), nu, 0.0) <= a)
    assert np.mean(unguarded) > 0.08
    fell_back = [r for r in res if not r.assumes_independent_pixels]
    assert len(fell_back) > 0.8 * n
    assert all("spread wider than their pixels allow" in r.message for r in fell_back)
    assert rate < 0.03, rate


def test_pooled_spread_is_the_image_means_variance():
    """The pooled per-batch variance equals the image means' variance in expectation (independent
    pixels), and the channels are weighed as the statistic weighs them (relative errors averaged
    over the channels whose reference is positive)."""
    rng = np.random.default_rng(9)
    ref = np.ones(SHAPE + (3,)) * np.array([1.0, 2.0, 0.0])
    m = ref[None] * (1.0 + 0.1 * rng.normal(size=(4000,) + SHAPE + (3,)))
    s2, nu, _ = checks.pooled_spread(m, ref, MASK)
    g, _, _ = checks.per_batch_relative(m, ref, MASK)
    assert s2 == pytest.approx(float(np.var(g, ddof=1)), rel=0.1)
    w, unit = checks.channel_weights(ref, MASK)
    assert unit == "relative" and w[2] == 0 and w[0] == pytest.approx(2 * w[1])
    assert nu > 0.9 * SHAPE[0] * SHAPE[1] * 3999
