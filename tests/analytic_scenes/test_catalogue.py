"""Every closed form against an independent numerical integration.

The references use closed forms (or, for BRDF albedos, a lobe-frame or
half-vector quadrature); each test here integrates the same quantity another
way: brute-force area or angle quadrature, a Neumann series, or a dense
midpoint rule over the pixel footprint.
"""
import math

import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes import closed_forms as cf
from analytic_scenes.reference import first_hit

RNG_SEED = 20261213


def _area_irradiance(p, n, sample_surface, count=600):
    """E(p) = int Le cos_x cos_y / d^2 dA by tensor Gauss-Legendre over the light's parameter square."""
    x, w = np.polynomial.legendre.leggauss(count)
    x, w = 0.5 * (x + 1), 0.5 * w
    U, V = np.meshgrid(x, x, indexing="ij")
    W = np.outer(w, w)
    y, ny, jac = sample_surface(U, V)
    v = y - p
    d2 = np.sum(v * v, -1)
    d = np.sqrt(d2)
    cx = np.sum(v * n, -1) / d
    cy = -np.sum(v * ny, -1) / d
    f = np.where((cx > 0) & (cy > 0), cx * cy / d2, 0.0) * jac
    return float(np.sum(f * W))


def test_catalogue_has_at_least_ten_scenes():
    assert len(A.names()) >= 10


def test_unknown_scene_lists_close_names():
    with pytest.raises(A.UnknownSceneError, match="open-furnace-diffuse"):
        A.get("open-furnace-difuse")


@pytest.mark.parametrize("name", A.names())
def test_reference_is_finite_and_masks_are_sane(name):
    e = A.get(name)
    for m in ("center", "box"):
        r = e.reference(measurement=m)
        assert r.value.shape == (32, 32, 3)
        assert np.all(np.isfinite(r.value)) and np.all(r.value >= 0)
        assert r.mask.mean() > 0.5
    assert e.derivation.strip(), "every scene documents its derivation"


def test_open_furnace_matches_hemisphere_quadrature():
    # int fr cos d omega over the hemisphere by midpoint rule in (theta, phi)
    n = 2000
    th = (np.arange(n) + 0.5) * (math.pi / 2) / n
    integral = np.sum(np.cos(th) * np.sin(th)) * (math.pi / 2) / n * 2 * math.pi / math.pi
    e = A.get("open-furnace-diffuse")
    r = e.reference(measurement="center")
    sph = r.value[16, 16]
    np.testing.assert_allclose(sph, np.asarray(A.catalogue.OPEN_ALBEDO) * integral, rtol=1e-6)
    np.testing.assert_allclose(r.value[0, 0], A.catalogue.ENV_LE)


@pytest.mark.parametrize("rho", [0.5, 0.9, 0.99])
def test_closed_furnace_matches_neumann_series(rho):
    e = A.get(f"closed-furnace-{rho:g}")
    r = e.reference(measurement="box")
    series = np.asarray(A.catalogue.CLOSED_LE) * sum(rho**k for k in range(20000))
    np.testing.assert_allclose(r.value[5, 7], series, rtol=1e-10)
    assert r.mask.all()


def test_point_light_sphere_matches_neumann_series():
    # B_0 = rho E0 / pi, each interreflection multiplies by rho (uniform irradiance inside a sphere)
    e = A.get("point-light-sphere")
    b = sum(0.5 * math.pi / math.pi * 0.5**k for k in range(200))
    np.testing.assert_allclose(e.reference(measurement="center").value, b, rtol=1e-12)


@pytest.mark.parametrize("mu", [1.0, 0.83, 0.5, 0.21, 0.05])
def test_phong_albedo_matches_normal_frame_quadrature(mu):
    n_exp = 20.0
    N = 1500
    th = (np.arange(N) + 0.5) * (math.pi / 2) / N
    ph = (np.arange(2 * N) + 0.5) * math.pi / N
    T, P = np.meshgrid(th, ph, indexing="ij")
    wi = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    r = np.array([-math.sqrt(1 - mu * mu), 0.0, mu])
    f = (n_exp + 2) / (2 * math.pi) * np.maximum(wi @ r, 0) ** n_exp * np.cos(T) * np.sin(T)
    brute = f.sum() * (math.pi / 2 / N) * (math.pi / N)
    assert cf.phong_albedo(mu, n_exp)[0] == pytest.approx(brute, rel=2e-5)
    assert cf.directional_albedo("phong", n_exp, mu) == pytest.approx(brute, rel=5e-5)


def _direction_quadrature(mu, a, g2):
    """Albedo by integrating fr cos over wi in (cos theta_i, phi_i) with the BRDF itself, D G2 / (4 mu_o mu_i)."""
    x, w = np.polynomial.legendre.leggauss(400)
    ci, wc = 0.5 * (x + 1), 0.5 * w
    ph, wp = np.polynomial.legendre.leggauss(400)
    ph, wp = math.pi * (ph + 1), math.pi * wp
    C, P = np.meshgrid(ci, ph, indexing="ij")
    si = np.sqrt(1 - C**2)
    wi = np.stack([si * np.cos(P), si * np.sin(P), C], -1)
    wo = np.array([math.sqrt(1 - mu * mu), 0, mu])
    h = wi + wo
    h /= np.linalg.norm(h, axis=-1, keepdims=True)
    fr = cf.ggx_d(h[..., 2], a) * g2(mu, C) / (4 * mu * C)
    return float(np.einsum("i,ij,j->", wc, fr * C, wp))


def test_ggx_albedo_matches_mitsuba_and_direction_quadrature():
    # Mitsuba 3.9.1's own BSDF sampling weights give 0.8773 at normal incidence, alpha 0.3 (shared/MITSUBA.md)
    assert cf.ggx_albedo(1.0, 0.3)[0] == pytest.approx(0.8773, abs=1e-4)
    a = 0.3
    for mu in (0.9, 0.4, 0.15):
        brute = _direction_quadrature(mu, a, lambda mo, mi: cf.ggx_g1(mo, a) * cf.ggx_g1(mi, a))
        assert cf.ggx_albedo(mu, a)[0] == pytest.approx(brute, rel=2e-4)


def test_height_correlated_ggx_albedo_matches_direction_quadrature_and_bounds():
    """The height-correlated G2 = 1 / (1 + Lambda_o + Lambda_i) (Cycles' GGX), integrated over
    directions with Lambda written out here; equal to the separable albedo at normal incidence
    (Lambda(n) = 0) and above it elsewhere (1 + a + b <= (1 + a)(1 + b))."""
    a = 0.3

    def lam(c):
        return 0.5 * (np.sqrt(1 + a * a * (1 - c * c) / (c * c)) - 1)
    assert cf.ggx_albedo(1.0, a, shadowing="correlated")[0] == pytest.approx(cf.ggx_albedo(1.0, a)[0], rel=1e-12)
    for mu in (0.9, 0.4, 0.15):
        brute = _direction_quadrature(mu, a, lambda mo, mi: 1 / (1 + lam(mo) + lam(mi)))
        hc = cf.ggx_albedo(mu, a, shadowing="correlated")[0]
        assert hc == pytest.approx(brute, rel=2e-4)
        assert hc > cf.ggx_albedo(mu, a)[0]
    # the scene reads its own convention
    e = A.get("ggx-correlated-furnace")
    assert e.scene().objects[0].material.shadowing == "correlated"


def test_schlick_shadowed_ggx_albedo_matches_direction_quadrature():
    """LuxCore's metal2 convention: GGX D with Schlick's G1 = mu / (mu (1 - k) + k), k = alpha^2
    (SchlickDistribution_SchlickG with roughness u v = alpha^2), written out here and integrated
    over directions; G1 is 1 at normal incidence."""
    a = 0.3
    k = a * a

    def g1(c):
        return c / (c * (1 - k) + k)
    for mu in (0.9, 0.4, 0.15):
        brute = _direction_quadrature(mu, a, lambda mo, mi: g1(mo) * g1(mi))
        assert cf.ggx_albedo(mu, a, shadowing="schlick")[0] == pytest.approx(brute, rel=2e-4)
    assert cf.schlick_g1(1.0, a) == pytest.approx(1.0, rel=1e-15)
    e = A.get("schlick-furnace")
    assert e.scene().objects[0].material.shadowing == "schlick"


@pytest.mark.parametrize("shadowing", ["separable", "correlated", "schlick"])
def test_the_in_place_ggx_albedo_is_the_formula_to_the_bit(shadowing):
    """ggx_albedo works in place for speed: the same half-vector quadrature written as plain
    expressions (new arrays, ggx_g2) gives the same albedos to the bit, at grazing, middle and
    normal incidence and a narrow and a wide lobe. (A changed formula fails it, planted: Lambda as
    sqrt(...) / 2 - 1. An intermediate moved by an ulp, as by (1 - c2) / c2 alpha^2 for
    alpha^2 (1 - c2) / c2, does not: it vanishes in the sums of 32768 terms, as it should.)"""
    mus = np.array([1e-6, 0.03, 0.5, 1.0])
    for a in (1e-3, 0.3):
        u, wu = cf.gauss_legendre(256, 0.0, 1.0)
        tan_m = a * np.tan(u * math.pi / 2)
        dtan = a * math.pi / 2 / np.cos(u * math.pi / 2) ** 2
        cos_m = 1 / np.sqrt(1 + tan_m**2)
        sin_m = tan_m * cos_m
        jac = sin_m * cos_m**2 * dtan
        phi, wp = cf.gauss_legendre(256, 0.0, 2 * math.pi)
        phi, wp = phi[:128], 2.0 * wp[:128]
        sx = sin_m[:, None] * np.cos(phi)[None, :]
        cz = np.broadcast_to(cos_m[:, None], sx.shape)
        dj = (cf.ggx_d(cos_m, a) * jac)[:, None]
        plain = []
        for mo in mus:
            so = math.sqrt(max(0.0, 1 - mo * mo))
            wom = sx * so + cz * mo
            wi_z = 2 * wom * cz - mo
            ok = (wi_z > 0) & (wom > 0)
            val = dj * cf.ggx_g2(mo, np.where(ok, wi_z, 1.0), a, shadowing) * wom / mo
            plain.append(wu @ np.where(ok, val, 0.0) @ wp)
        assert cf.ggx_albedo(mus, a, shadowing=shadowing).tolist() == plain, (shadowing, a)


def test_sphere_light_irradiance_matches_area_integration():
    rng = np.random.default_rng(RNG_SEED)
    c, r = np.array(A.catalogue.SPHERE_LIGHT["center"]), A.catalogue.SPHERE_LIGHT["radius"]

    def sphere(U, V):
        z = 2 * U - 1
        phi = 2 * math.pi * V
        s = np.sqrt(1 - z * z)
        ny = np.stack([s * np.cos(phi), s * np.sin(phi), z], -1)
        return c + r * ny, ny, np.full(U.shape, 4 * math.pi * r * r)

    for _ in range(4):
        p = np.array([*rng.uniform(-2, 2, 2), 0.0])
        e_ref = cf.sphere_light_irradiance(p[None], np.array([[0, 0, 1.0]]), c, r, (1, 1, 1))[0, 0]
        assert e_ref == pytest.approx(_area_irradiance(p, np.array([0, 0, 1.0]), sphere), rel=1e-6)


def test_polygon_formula_matches_area_integration_and_published_factor():
    rng = np.random.default_rng(RNG_SEED + 1)
    for corner, e0, e1, _ in A.catalogue.RECT_LIGHTS:
        corner, e0, e1 = (np.asarray(v, float) for v in (corner, e0, e1))
        area = np.linalg.norm(np.cross(e0, e1))
        ny = np.cross(e0, e1) / area

        def rect(U, V):
            return corner + U[..., None] * e0 + V[..., None] * e1, np.broadcast_to(ny, U.shape + (3,)), np.full(U.shape, area)

        verts = np.array([corner, corner + e0, corner + e0 + e1, corner + e1])
        for _ in range(3):
            p = np.array([*rng.uniform(-2, 2, 2), 0.0])
            e_ref = cf.polygon_irradiance(p[None], np.array([[0, 0, 1.0]]), verts, (1, 1, 1))[0, 0]
            assert e_ref == pytest.approx(_area_irradiance(p, np.array([0, 0, 1.0]), rect, 400), rel=1e-6)
    # Published configuration factor (Howell's catalogue, element to parallel rectangle with the
    # normal through a corner): F(A = B = 1) = 0.1385 in the tables; pi * F = E / Le.
    assert cf.parallel_rectangle_corner_view_factor(1.0, 1.0, 1.0) == pytest.approx(0.1385, abs=5e-5)
    for a, b, c in [(1.0, 1.0, 1.0), (0.5, 2.0, 1.3), (3.0, 0.2, 0.7)]:
        verts = np.array([[0, 0, c], [0, b, c], [a, b, c], [a, 0, c]], float)
        e = cf.polygon_irradiance(np.zeros((1, 3)), np.array([[0, 0, 1.0]]), verts, (1, 1, 1))[0, 0]
        assert e / math.pi == pytest.approx(cf.parallel_rectangle_corner_view_factor(a, b, c), rel=1e-12)


def test_disk_view_factor_matches_area_integration():
    rng = np.random.default_rng(RNG_SEED + 2)
    c, r = np.array(A.catalogue.DISK_LIGHT["center"]), A.catalogue.DISK_LIGHT["radius"]

    def disk(U, V):
        rr = r * np.sqrt(U)
        phi = 2 * math.pi * V
        y = np.stack([c[0] + rr * np.cos(phi), c[1] + rr * np.sin(phi), np.full(U.shape, c[2])], -1)
        return y, np.broadcast_to([0, 0, -1.0], U.shape + (3,)), np.full(U.shape, math.pi * r * r)

    for _ in range(4):
        p = np.array([*rng.uniform(-2, 2, 2), 0.0])
        s = math.hypot(*(p[:2] - c[:2]))
        f = cf.parallel_disk_view_factor(c[2], s, r)
        assert math.pi * f == pytest.approx(_area_irradiance(p, np.array([0, 0, 1.0]), disk), rel=1e-6)
    # on the axis the factor is r^2 / (h^2 + r^2)
    assert cf.parallel_disk_view_factor(2.0, 0.0, 1.0) == pytest.approx(1 / 5)


@pytest.mark.parametrize("name", ["sphere-light-plane", "rect-lights-plane", "disk-light-plane", "ggx-furnace"])
def test_box_reference_matches_dense_midpoint_over_footprint(name):
    e = A.get(name)
    scene = e.scene(12, 12)
    ref = e.reference(scene, "box")
    shade = e.shade(scene)
    rng = np.random.default_rng(RNG_SEED + 3)
    cam = scene.camera
    pix = np.argwhere(ref.mask)
    for i, j in pix[rng.choice(len(pix), 6, replace=False)]:
        k = 40
        u = (np.arange(k) + 0.5) / k
        U, V = np.meshgrid(u, u, indexing="ij")
        d = cam.directions(np.full(k * k, i), np.full(k * k, j), U.ravel(), V.ravel())
        o = np.broadcast_to(np.asarray(cam.origin, float), d.shape)
        val, _ = shade(o, d)
        np.testing.assert_allclose(ref.value[i, j], val.mean(0), rtol=2e-4, atol=1e-12)


def test_box_mask_excludes_pixels_that_straddle_a_silhouette():
    e = A.get("open-furnace-diffuse")
    scene = e.scene(16, 16)
    ref = e.reference(scene, "box")
    cam = scene.camera
    for i, j in np.argwhere(~ref.mask):
        u = np.linspace(0, 1, 9)
        U, V = np.meshgrid(u, u, indexing="ij")
        d = cam.directions(np.full(81, i), np.full(81, j), U.ravel(), V.ravel())
        _, idx = first_hit(scene, np.broadcast_to(np.asarray(cam.origin, float), d.shape), d)
        assert len(np.unique(idx)) > 1
    assert (~ref.mask).sum() > 0


def test_a_kept_reference_is_the_one_computed_afresh_and_cannot_be_changed():
    """AnalyticScene.reference keeps its last references by (scene, measurement): the same values
    as computing it again, read-only (a caller that wrote into one would change every later
    case's answer), one per scene and measurement, and at most REFERENCES_KEPT of them."""
    from analytic_scenes.catalogue import REFERENCES_KEPT
    from analytic_scenes.reference import pixel_reference
    e = A.get("sphere-light-plane")
    s = e.scene(6, 4)
    got = e.reference(s, "box")
    fresh = pixel_reference(s.camera, e.shade(s), "box")
    assert np.array_equal(got.value, fresh.value) and np.array_equal(got.mask, fresh.mask)
    assert e.reference(e.scene(6, 4), "box") is got                 # an equal scene: the kept one
    with pytest.raises(ValueError, match="read-only"):
        got.value[0, 0, 0] = 1.0
    assert e.reference(s, "center") is not got and e.reference(e.scene(4, 6), "box").value.shape == (6, 4, 3)
    for w in range(1, REFERENCES_KEPT + 3):
        e.reference(e.scene(w, 2), "box")
    assert len(e._references) == REFERENCES_KEPT
    from dataclasses import replace           # an entry made from another keeps none of its references
    assert replace(e, name="another")._references == {}
