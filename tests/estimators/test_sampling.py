"""Every sampler: chi-square goodness of fit, inverse round trip, closed-form
spot values; every material: weight = eval * cos / pdf and pdf consistent
with the samples (chi-square over the sphere). The chi-square tests of this
module are one family at 1% (Sidak; their count, ``CHI2_TESTS``, comes from
the parametrisations below and is handed to ``gof.chi2_gof``). A chi-square that
fails writes its tables (expected, observed, difference) under
``$FURNACE_TEST_OUTPUT`` (default ``.pytest-output``) and names the file. Every
test draws from a seed of its own name (``zlib.crc32``: the same in every
process, unlike ``hash``)."""
import math
import os
import zlib
from pathlib import Path

import numpy as np
import pytest

from estimators import materials as M
from estimators import sampling as S
from harness.stats import gof

N = 200_000
FAMILY_ALPHA = 0.01
SPH = gof.SphereDomain()


def _u(seed, n=N):
    return np.random.default_rng(seed).random((2, n))


def _seed(name: str) -> int:
    return zlib.crc32(name.encode())


def _chi2(samples, pdf, domain, *, test: str, res):
    """One chi-square of the module's family (``CHI2_TESTS`` of them at ``FAMILY_ALPHA``): the
    result, asserted; on failure its tables are written and named in the message."""
    r = gof.chi2_gof(samples, pdf, domain, FAMILY_ALPHA, res=res, test_count=len(CHI2_TESTS))
    if not r.passed:
        out = Path(os.environ.get("FURNACE_TEST_OUTPUT", ".pytest-output")) / "chi2" / f"{test}.txt"
        where = gof.write_tables(r, out)
        raise AssertionError(f"{test}: {r.message} (p = {r.p_value:.3g} < {r.alpha:.3g}); tables in {where}")
    return r


DIRECTION_SAMPLERS = {
    "uniform-hemisphere": (lambda u1, u2: S.sample_uniform_hemisphere(u1, u2),
                           lambda w: S.pdf_uniform_hemisphere_sa(w[:, 2]), S.invert_uniform_hemisphere),
    "cosine-hemisphere": (lambda u1, u2: S.sample_cosine_hemisphere(u1, u2),
                          lambda w: S.pdf_cosine_hemisphere_sa(w[:, 2]), S.invert_cosine_hemisphere),
    "phong-lobe-n7": (lambda u1, u2: S.sample_phong_lobe(u1, u2, 7.0),
                      lambda w: S.pdf_phong_lobe_sa(w[:, 2], 7.0), lambda w: S.invert_phong_lobe(w, 7.0)),
    "uniform-sphere": (lambda u1, u2: S.sample_uniform_sphere(u1, u2),
                       lambda w: S.pdf_uniform_sphere_sa(w[:, 2]), S.invert_uniform_sphere),
    "cone-0.8": (lambda u1, u2: S.sample_cone(u1, u2, 0.8),
                 lambda w: S.pdf_cone_sa(w[:, 2], 0.8), lambda w: S.invert_cone(w, 0.8)),
}


@pytest.mark.parametrize("name", list(DIRECTION_SAMPLERS))
def test_direction_sampler_chi2(name):
    sample, pdf, _ = DIRECTION_SAMPLERS[name]
    u = _u(_seed(name))
    w = sample(u[0], u[1])
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0, rtol=1e-12)
    _chi2(w, pdf, SPH, test=f"direction-{name}", res=(40, 80))


@pytest.mark.parametrize("name", list(DIRECTION_SAMPLERS))
def test_direction_sampler_inverse_round_trip(name):
    sample, _, invert = DIRECTION_SAMPLERS[name]
    u = _u(7, 5000) * 0.998 + 0.001
    u1, u2 = invert(sample(u[0], u[1]))
    np.testing.assert_allclose(u1, u[0], atol=1e-9)
    np.testing.assert_allclose(u2, u[1], atol=1e-9)


def test_spot_values():
    assert S.pdf_cosine_hemisphere_sa(1.0) == pytest.approx(1 / math.pi)
    assert S.pdf_uniform_hemisphere_sa(0.3) == pytest.approx(1 / (2 * math.pi))
    assert S.pdf_phong_lobe_sa(1.0, 7.0) == pytest.approx(8 / (2 * math.pi))
    assert S.pdf_cone_sa(0.9, 0.8) == pytest.approx(1 / (2 * math.pi * 0.2))
    assert S.pdf_cone_sa(0.7, 0.8) == 0.0
    # int D(m) cos(theta_m) d omega = 1 for GGX (projected-area normalisation)
    x, w = np.polynomial.legendre.leggauss(2000)
    c = 0.5 * (x + 1)
    assert np.sum(0.5 * w * S.ggx_d(c, 0.3) * c) * 2 * math.pi == pytest.approx(1.0, rel=1e-6)


def test_area_samplers_chi2_and_inverse():
    u = _u(_seed("area"))
    corner, e0, e1 = np.array([1.0, 2, 3]), np.array([2.0, 0, 0]), np.array([0.5, 1.0, 0])
    p = S.sample_parallelogram_area(u[0], u[1], corner, e0, e1)
    s, t = S.invert_parallelogram(p, corner, e0, e1)
    np.testing.assert_allclose(np.stack([s, t]), u, atol=1e-12)
    _chi2(np.stack([s, t], 1), lambda c: np.ones(len(c)), gof.Square(), test="area-parallelogram", res=20)
    xy = S.sample_disk_area(u[0], u[1])
    r2, ph = S.invert_disk(xy)
    np.testing.assert_allclose(r2, u[0], atol=1e-12)
    pts = S.sample_sphere_area(u[0], u[1], np.array([1.0, 0, 0]), 2.0)
    np.testing.assert_allclose(np.linalg.norm(pts - [1, 0, 0], axis=1), 2.0)
    dirs = (pts - [1, 0, 0]) / 2.0
    _chi2(dirs, lambda w: np.full(len(w), 1 / (4 * math.pi)), SPH, test="area-sphere", res=(20, 40))
    # disk: uniform in area means the fraction inside radius r is r^2
    inside = np.mean(np.hypot(xy[:, 0], xy[:, 1]) < 0.5)
    assert abs(inside - 0.25) < 5 * math.sqrt(0.25 * 0.75 / N)


def test_discrete_light_selection():
    pmf = S.light_pick_pmf([14.1, 3.77, 0.87], "power")
    np.testing.assert_allclose(pmf.sum(), 1.0)
    idx, p = S.sample_discrete(np.random.default_rng(_seed("light-selection")).random(N), pmf)
    counts = np.bincount(idx, minlength=3)
    chi = np.sum((counts - N * pmf) ** 2 / (N * pmf))
    from harness.stats.distributions import chi2_sf
    assert chi2_sf(chi, 2) > gof.sidak_level(FAMILY_ALPHA, len(CHI2_TESTS)), f"light selection: chi^2 = {chi:.4g} on 2 dof"
    np.testing.assert_allclose(p, pmf[idx])
    u = S.invert_discrete(np.array([0, 1, 2]), pmf, 0.5)
    assert S.sample_discrete(u, pmf)[0].tolist() == [0, 1, 2]
    np.testing.assert_allclose(S.light_pick_pmf([5.0, 1.0], "uniform"), [0.5, 0.5])
    w = S.luminance_weights()
    assert w.sum() == pytest.approx(1.0, abs=1e-3) and w[1] > w[0] > w[2]


def test_the_luminance_weights_are_colour_sciences_srgb_y_row_to_the_bit():
    import warnings
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*SciPy.*")
        import colour
    y_row = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ)[1]
    assert S.luminance_weights().tolist() == [float(x) for x in y_row]


COMPONENTS = [M.Component("lambertian", (0.7, 0.5, 0.2)), M.Component("phong", (0.9, 0.9, 0.9), 12.0),
              M.Component("ggx", (1.0, 1.0, 1.0), 0.3), M.Component("ggx", (0.8, 0.8, 0.8), 0.7),
              M.Component("ggx-schlick", (1.0, 1.0, 1.0), 0.3)]


@pytest.mark.parametrize("comp", COMPONENTS, ids=lambda c: f"{c.kind}-{c.param:g}")
@pytest.mark.parametrize("mode", ["brdf", "uniform"])
def test_material_weight_is_eval_cos_over_pdf(comp, mode):
    rng = np.random.default_rng(5)
    n = 20000
    mu = 0.35
    wo = np.tile([math.sqrt(1 - mu * mu), 0.0, mu], (n, 1))
    u = rng.random((2, n))
    wi, weight, pdf, delta = M.sample(comp, wo, u[0], u[1], mode)
    assert not delta.any()
    f = M.eval_fr(comp, wo, wi)
    ok = (pdf > 0) & (wi[:, 2] > 0)
    expect = f[ok] * (wi[ok, 2] / pdf[ok])[:, None]
    np.testing.assert_allclose(weight[ok], expect, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(M.pdf_sa(comp, wo[ok], wi[ok], mode), pdf[ok], rtol=1e-9)
    assert np.all(weight[~ok] == 0)


CHI2_COMPONENTS = COMPONENTS[1:]
"""The lobes whose sampling is tested against their pdf (the Lambertian's is the cosine sampler above)."""


@pytest.mark.parametrize("comp", CHI2_COMPONENTS, ids=lambda c: f"{c.kind}-{c.param:g}")
def test_material_sampling_matches_its_pdf_chi2(comp):
    rng = np.random.default_rng(_seed(f"material-{comp.kind}-{comp.param:g}"))
    mu = 0.6
    wo = np.tile([math.sqrt(1 - mu * mu), 0.0, mu], (N, 1))
    u = rng.random((2, N))
    wi, _, pdf, _ = M.sample(comp, wo, u[0], u[1], "brdf")

    def density(w):
        return M.pdf_sa(comp, np.tile(wo[0], (len(w), 1)), w, "brdf")
    # directions sampled below the horizon carry zero weight: their density is the
    # lobe's (Phong) or the visible normal's reflection (GGX), so test the upper part only
    up = wi[:, 2] > 0
    _chi2(wi[up], lambda w: density(w) / up.mean(), SPH, test=f"material-{comp.kind}-{comp.param:g}", res=(40, 80))


def test_dielectric_fresnel_and_energy():
    f, cos_t = M.fresnel_dielectric(np.array([1.0]), 1.5)
    assert f[0] == pytest.approx(0.04)                        # ((1.5-1)/(1.5+1))^2
    f, _ = M.fresnel_dielectric(np.array([0.1]), 1 / 1.5)    # beyond the critical angle from inside
    assert f[0] == 1.0
    c = M.Component("dielectric", (1, 1, 1), 1.5)
    n = 50000
    rng = np.random.default_rng(8)
    mu = 0.7
    wo = np.tile([math.sqrt(1 - mu * mu), 0.0, mu], (n, 1))
    wi, w, _, delta = M.sample(c, wo, rng.random(n), rng.random(n), "brdf")
    assert delta.all()
    refl = wi[:, 2] > 0
    # Snell: eta sin_t = sin_i for refracted directions
    np.testing.assert_allclose(1.5 * np.hypot(wi[~refl, 0], wi[~refl, 1]), math.sqrt(1 - mu * mu), rtol=1e-12)
    np.testing.assert_allclose(w[~refl], 1 / 1.5**2)


CHI2_TESTS = ([f"direction-{n}" for n in DIRECTION_SAMPLERS] + ["area-parallelogram", "area-sphere", "light-selection"]
              + [f"material-{c.kind}-{c.param:g}" for c in CHI2_COMPONENTS])
"""Every chi-square of this module, from the parametrisations above: the family Sidak corrects over."""


def test_the_family_counts_every_chi_square_of_this_module():
    import ast
    tree = ast.parse(Path(__file__).read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "_chi2"]
    # two _chi2 calls in the area test, one per parametrised direction and material case, and the
    # light-selection test's own chi-square
    assert len(calls) == 4 and len(CHI2_TESTS) == len(DIRECTION_SAMPLERS) + 2 + 1 + len(CHI2_COMPONENTS) == 12
