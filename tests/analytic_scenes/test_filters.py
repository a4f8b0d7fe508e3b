"""Pixel filters and the filter-weighted pixel measurement."""
import re

import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes.filters import FilterError, parse_filter
from analytic_scenes.reference import pixel_reference


@pytest.mark.parametrize("text, canon, radius", [
    ("box", "box", 0.5), ("gaussian:0.5", "gaussian:0.5,2", 2.0), ("gaussian:0.5,1.5@open", "gaussian:0.5,1.5@open", 1.5),
    ("blackman-harris:1.5", "blackman-harris:1.5", 0.75), ("mitchell:0.3333,0.3333", "mitchell:0.3333,0.3333,2", 2.0),
    ("tent:1", "tent:1", 1.0)])
def test_written_forms(text, canon, radius):
    f = parse_filter(text)
    assert f.text == canon and f.radius == radius and parse_filter(f.text) == f


@pytest.mark.parametrize("text, msg", [
    ("lanczos:3", "unknown pixel filter 'lanczos'"), ("gaussian", "write it as gaussian:STDDEV[,RADIUS]"),
    ("gaussian:-1", "must be > 0"), ("tent:x", "must be numbers"), ("box@edge", "@film"), ("", "must be a name"),
    ("gaussian:nan", "finite"), ("tent:100", "beyond what furnace integrates")])
def test_malformed_filters_are_named(text, msg):
    with pytest.raises(FilterError, match=re.escape(msg)):
        parse_filter(text)


def test_weights_follow_their_definitions():
    g = parse_filter("gaussian:0.5")
    assert g.weight(0.0) == pytest.approx(1 - np.exp(-8)) and g.weight(2.0) == 0 and g.weight(2.1) == 0
    m = parse_filter("mitchell:0.3333333333333333,0.3333333333333333")
    # Mitchell-Netravali B = C = 1/3: k(0) = 8/9, k(1) = 1/18, k(2) = 0, negative lobe between 1 and 2
    assert m.weight(0.0) == pytest.approx(8 / 9) and m.weight(1.0) == pytest.approx(1 / 18)
    assert m.weight(2.0) == pytest.approx(0.0, abs=1e-12) and m.weight(2.01) == 0
    assert m.weight(1.5) < 0
    bh = parse_filter("blackman-harris:1.5")
    assert bh.weight(0.0) == pytest.approx(1.0, abs=1e-12) and bh.weight(0.75) == pytest.approx(6e-5, abs=1e-6)
    # each integrates (1D) as a filter should: trapezoid on a fine grid
    for f, expect in ((g, None), (parse_filter("tent:1"), 1.0)):
        x = np.linspace(-f.radius, f.radius, 200001)
        area = np.trapezoid(f.weight(x), x)
        assert area > 0 and (expect is None or area == pytest.approx(expect, rel=1e-6))


def test_the_general_code_gives_the_box_reference_for_a_box():
    for name in ("sphere-light-plane", "open-furnace-diffuse", "disk-light-plane"):
        e = A.get(name)
        s = e.scene(12, 12)
        b, g = e.reference(s, "box"), pixel_reference(s.camera, e.shade(s), "box@open")
        m = b.mask & g.mask
        assert (b.mask == g.mask).all()
        assert np.allclose(b.value[m], g.value[m], rtol=1e-8, atol=0)


def test_a_uniform_image_is_unchanged_by_any_filter():
    e = A.get("closed-furnace-0.9")
    s = e.scene(10, 10)
    for f in ("gaussian:0.5", "mitchell:0.33,0.33", "blackman-harris:1.5", "tent:1@open"):
        r = pixel_reference(s.camera, e.shade(s), f)
        assert r.mask.all() and np.allclose(r.value, e.reference(s).value, rtol=1e-12)


@pytest.mark.parametrize("filt, wrong", [pytest.param("gaussian:0.5", "gaussian:0.55", marks=pytest.mark.slow),  # (30-50 s)
                                         ("mitchell:0.3333333333333333,0.3333333333333333", "mitchell:1,0"),
                                         ("tent:1@open", "tent:1.1@open")])
def test_the_filtered_measurement_is_what_splatting_samples_converges_to(filt, wrong):
    """An independent computation: N film points drawn uniformly (over the film, or the film grown
    by the radius for @open), each radiance splatted with the filter's weights into every pixel in
    reach, divided by the summed weights -- what a splatting renderer does. It must agree with the
    quadrature on the unmasked pixels within its Monte Carlo error."""
    e = A.get("sphere-light-plane")
    H, W = 16, 16
    s = e.scene(W, H)
    f = parse_filter(filt)
    ref = pixel_reference(s.camera, e.shade(s), filt)
    pad = 0.0 if f.border == "film" else f.radius
    rng = np.random.default_rng(5)
    num, den = np.zeros((H, W, 3)), np.zeros((H, W))
    a2, b2, c2 = np.zeros((H, W, 3)), np.zeros((H, W, 3)), np.zeros((H, W))
    shade = e.shade(s)
    for _ in range(20):
        n = 100_000
        x = rng.uniform(-pad, W + pad, n)
        y = rng.uniform(-pad, H + pad, n)
        z = np.zeros(n, dtype=np.int64)
        d = s.camera.directions(z, z, x, y)
        o = np.broadcast_to(np.asarray(s.camera.origin, float), d.shape)
        L, _ = shade(o, d)
        wx = f.weight(x[None, :] - (np.arange(W)[:, None] + 0.5))       # (W, n)
        wy = f.weight(y[None, :] - (np.arange(H)[:, None] + 0.5))       # (H, n)
        den += wy @ wx.T
        c2 += (wy ** 2) @ (wx ** 2).T
        for c in range(3):
            num[:, :, c] += (wy * L[:, c]) @ wx.T
            a2[:, :, c] += (wy ** 2 * L[:, c] ** 2) @ (wx ** 2).T
            b2[:, :, c] += (wy ** 2 * L[:, c]) @ (wx ** 2).T
    est = num / den[..., None]
    # the ratio estimator's standard error (delta method): sqrt(sum w^2 (L - est)^2) / sum w
    se = np.sqrt(np.maximum(a2 - 2 * est * b2 + est ** 2 * c2[..., None], 0.0)) / den[..., None] + 1e-12
    m = ref.mask
    assert m.sum() >= 20
    z = (est - ref.value)[m] / se[m]
    assert np.abs(z).max() < 5.0, (filt, np.abs(z).max())
    assert not np.allclose(ref.value[m], e.reference(s).value[m], rtol=1e-3)   # the filter does change them
    # and the comparison sees a filter 10% too wide (a B-spline for Mitchell's 1/3, 1/3)
    other = pixel_reference(s.camera, e.shade(s), wrong)
    both = m & other.mask
    assert np.abs((est - other.value)[both] / se[both]).max() > 5.0, wrong
