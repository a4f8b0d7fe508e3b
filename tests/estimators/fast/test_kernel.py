"""The struct-of-arrays kernel (``estimators.fast``) against the general loop and the closed forms.

It draws its random numbers in its own order, so images differ sample by
sample; what must agree is the distribution. Each statistical check here is
shown to pass on the right estimator and to fail on a wrong one.
"""
import dataclasses

import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes.model import Lambertian, Rectangle
from estimators import ConfigError, applicable, get_variant
from estimators.compiled import compile_scene
from estimators.fast import FastTracer, ineligible
from estimators.fast.geometry import Geometry
from estimators.film import FilmRays
from estimators.moments import add_moments
from estimators.theory import finite_variance
from estimators.variants import BROKEN
from harness.batch import stack
from harness.renderers.reference import ReferenceRenderer
from harness.stats import checks, multiple
from harness.suite import exact_by_theory, reference_for

ALPHA = 0.01
FAST_SCENES = ["closed-furnace-0.5", "closed-furnace-0.9", "closed-furnace-0.99", "sphere-light-plane",
               "rect-lights-plane", "disk-light-plane"]
VARIANTS = ["uniform", "brdf", "light", "mis-balance", "mis-power", "brdf-rr-albedo", "uniform-rr-weight",
            "light-uniform-pick", "light-power-pick", "mis-balance-all-lights", "mis-power-solid-angle",
            "mis-balance-no-rr-in-mis", "mis-power-rr-weight", "mis-power-nrr"]


def test_which_scenes_the_fast_kernel_takes():
    cfg = get_variant("mis-power")
    taken = [n for n in A.names() if ineligible(compile_scene(A.get(n).scene(4, 4)), cfg) is None]
    assert taken == FAST_SCENES
    why = ineligible(compile_scene(A.get("open-furnace-diffuse").scene(4, 4)), cfg)
    assert "environment" in why
    assert "point" in ineligible(compile_scene(A.get("point-light-sphere").scene(4, 4)), cfg)
    # auto picks it where it can, the general loop elsewhere; the batch says which ran
    s = A.get("sphere-light-plane").scene(4, 4)
    assert ReferenceRenderer("mis-power").render(s, 1, 0).meta["kernel"] == "fast"
    assert ReferenceRenderer("mis-power", kernel="general").render(s, 1, 0).meta["kernel"] == "general"
    assert ReferenceRenderer("mis-power", specialise=False).render(s, 1, 0).meta["kernel"] == "general"
    m = A.get("mirror-furnace").scene(4, 4)
    assert ReferenceRenderer("mis-power").render(m, 1, 0).meta["kernel"] == "general"
    with pytest.raises(ConfigError, match="kernel='fast' cannot render this scene: .*environment"):
        ReferenceRenderer("mis-power", kernel="fast").render(m, 1, 0)
    with pytest.raises(ConfigError, match="kernel must be one of"):
        get_variant("brdf").replace(kernel="gpu")


def _cases():
    out = []
    for sc in FAST_SCENES:
        s = A.get(sc).scene(8, 8)
        for v in VARIANTS:
            cfg = get_variant(v)
            if applicable(s, cfg)[0] and finite_variance(s, cfg)[0]:
                out.append((sc, v))
    return out


def test_fast_kernel_is_unbiased_and_agrees_with_the_general_loop(render_stack):
    """Against the closed form (one-sample) and against the general loop (Welch), Holm at 1%
    family-wise over the whole matrix."""
    ps, labels = [], []
    for sc, v in _cases():
        kw = {"max_depth": 12} if get_variant(v).rr == "none" else {}
        e, s, fast = render_stack(v, sc, kernel="fast", B=8, seed0=3000, **kw)
        _, _, gen = render_stack(v, sc, kernel="general", B=8, seed0=4000, **kw)
        ref = reference_for(e, s, get_variant(v).replace(**kw))
        assert fast.nonfinite == 0
        if exact_by_theory(sc, v):
            # theory says exact: both kernels must hit the closed form (a t test would only
            # compare their rounding, ~1e-16)
            for st in (fast, gen):
                z = checks.zero_variance(st.means, st.variances, ref.value, ref.mask)
                assert z.passed, (sc, v, z.message)
            continue
        g = checks.global_mean_test(fast.means, ref.value, ref.mask, ALPHA)
        w = checks.welch_global(fast.means, gen.means, ref.mask, ALPHA)
        ps += [g.p_value, w.p_value]
        labels += [f"{sc}/{v}/fast-vs-closed-form: {g.message}", f"{sc}/{v}/fast-vs-general: {w.message}"]
    reject, _ = multiple.holm(ps, ALPHA)
    bad = [lab for lab, r in zip(labels, reject) if r]
    assert not bad, "\n".join(bad)
    assert len(ps) >= 80


def test_welch_against_the_general_loop_catches_a_wrong_fast_estimator(render_stack):
    e, s, wrong = render_stack("broken:light-pdf-x2", "disk-light-plane", kernel="fast", B=8, seed0=10)
    _, _, right = render_stack("light", "disk-light-plane", kernel="general", B=8, seed0=20)
    mask = e.reference(s, "box").mask
    assert not checks.welch_global(wrong.means, right.means, mask, ALPHA).passed
    _, _, fast_right = render_stack("light", "disk-light-plane", kernel="fast", B=8, seed0=30)
    assert checks.welch_global(fast_right.means, right.means, mask, ALPHA).passed


def _fast_target(fault):
    """The first scene a fault is known to bias that the fast kernel renders (None: no such scene)."""
    return next((sc for sc in BROKEN[fault].targets if sc in FAST_SCENES), None)


def test_every_fault_is_implemented_by_the_fast_kernel():
    """``ineligible`` never refuses a fault: each one the fast kernel can show has a target scene of
    its class; ``no-env-weight`` alone has nothing to act on there (no environment)."""
    from estimators.config import FAULTS
    C = compile_scene(A.get("closed-furnace-0.5").scene(4, 4))
    assert all(ineligible(C, get_variant("brdf").replace(fault=f)) is None for f in FAULTS)
    assert {f for f in FAULTS if _fast_target(f) is None} == {"no-env-weight"}


@pytest.mark.parametrize("fault", [f for f in BROKEN if _fast_target(f)])
def test_deliberate_faults_are_caught_in_the_fast_kernel(fault, render_stack):
    e, s, st = render_stack(f"broken:{fault}", _fast_target(fault), kernel="fast", B=10, seed0=77)
    ref = e.reference(s, "box")
    assert not checks.global_mean_test(st.means, ref.value, ref.mask, ALPHA).passed


@pytest.mark.parametrize("name", ["closed-furnace-0.5", "closed-furnace-0.99"])
def test_light_sampling_without_rr_is_exact_in_the_closed_furnace(name):
    # explicit light sampling by area from a point on the sphere gives rho Le exactly
    # (cos_x = cos_y = d / 2R): without RR every path returns Le (1 - rho^D) / (1 - rho)
    e = A.get(name)
    s = e.scene(8, 8)
    st = stack([ReferenceRenderer("light-nrr", kernel="fast", max_depth=12).render(s, 8, k) for k in range(4)])
    want = e.truncated(s, 12)
    mask = np.ones(want.shape[:2], bool)
    assert checks.zero_variance(st.means, st.variances, want, mask).passed
    # and the check fails when the path length is off by one
    assert not checks.zero_variance(st.means, st.variances, e.truncated(s, 11), mask).passed


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("name", FAST_SCENES)
def test_no_nan_or_inf_for_any_variant(name, dtype):
    from estimators import variant_names
    s = A.get(name).scene(6, 6)
    for v in variant_names():
        cfg = get_variant(v)
        if not applicable(s, cfg)[0] or cfg.rr == "none":
            continue
        b = ReferenceRenderer(v, kernel="fast", dtype=dtype).render(s, 4, 5)
        assert b.nonfinite == 0 and np.all(np.isfinite(b.mean)), (name, v, dtype)


def test_pool_and_window_boundaries_do_not_matter_in_distribution():
    """Tiny chunks (many pool refills, pixels split across windows) against the default."""
    e = A.get("closed-furnace-0.9")
    s = e.scene(5, 3)
    small = stack([ReferenceRenderer("mis-power", kernel="fast", chunk=64).render(s, 37, k) for k in range(8)])
    big = stack([ReferenceRenderer("mis-power", kernel="fast").render(s, 37, 100 + k) for k in range(8)])
    mask = np.ones((3, 5), bool)
    assert checks.welch_global(small.means, big.means, mask, ALPHA).passed
    ref = e.reference(s, "box")
    assert checks.global_mean_test(small.means, ref.value, ref.mask, ALPHA).passed


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("a,n,spp", [(0, 64, 8), (16, 48, 8), (3, 50, 7), (5, 3, 10), (0, 12, 1), (7, 40000, 50000)])
def test_moment_sums_by_pixel_run(a, n, spp, dtype):
    rng = np.random.default_rng(a + n + spp)
    L = rng.random((3, n)).astype(dtype)     # float32 samples are summed in float64 either way
    pix = np.arange(a, a + n) // spp
    npix = pix.max() + 1
    sums = np.zeros((3, 3, npix))
    add_moments(sums, L, a, spp)
    for k in range(3):
        for ch in range(3):
            want = np.bincount(pix, weights=L[ch].astype(np.float64) ** (k + 1), minlength=npix)
            np.testing.assert_allclose(sums[k, ch], want, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("pixel", ["center", "box"])
def test_film_rays_equal_camera_directions(pixel):
    cam = A.get("sphere-light-plane").scene(7, 5).camera
    spp = 3
    rays = FilmRays(cam, spp, pixel, np.float64)
    uv = np.random.default_rng(1).random((2, 40))
    got = rays(4, 44, lambda rows, n: uv.copy())
    pix = np.arange(4, 44) // spp
    rows, cols = np.divmod(pix, 7)
    u, v = (uv[0], uv[1]) if pixel == "box" else (np.full(40, 0.5), np.full(40, 0.5))
    np.testing.assert_allclose(got.T, cam.directions(rows, cols, u, v), rtol=0, atol=1e-14)


def _small_plane():
    """sphere-light-plane with a plane of 0.3 x 0.3: most camera rays miss it, so a pool of 256
    admits new camera rays while paths on the plane are under way."""
    s = A.get("sphere-light-plane").scene(16, 16)
    plane, light = s.objects
    small = dataclasses.replace(plane, shape=Rectangle((-0.15, -0.15, 0.0), (0.3, 0.0, 0.0), (0.0, 0.3, 0.0)))
    return dataclasses.replace(s, objects=(small, light))


def _samples(scene_name, variant, dtype, shortcuts, chunk, n=4096, spp=16, seed=5):
    """Per-path RGB radiance (3, n) of the fast kernel, its colour classes expanded."""
    s = _small_plane() if scene_name == "small-plane" else A.get(scene_name).scene(16, 16)
    cfg = get_variant(variant).replace(dtype=dtype, chunk=chunk)
    tr = FastTracer(compile_scene(s), cfg, shortcuts=shortcuts)
    rays = FilmRays(s.camera, spp, cfg.pixel, tr.dt)
    rng = np.random.Generator(np.random.SFC64(seed))
    L = tr.run(n, lambda i, j, g, out: rays(i, j, lambda rows, m: tr.sampler.uniform(g, rows, m, single=True), out), rng)
    if tr.palette is None:
        return tr, L.astype(np.float64)
    cls = np.zeros(n, int) if tr.path_class is None else tr.path_class.astype(int)
    return tr, tr.palette[cls].T * L[0].astype(np.float64)


SHORTCUT_VARIANTS = ["mis-power", "light", "brdf", "mis-balance-no-rr-in-mis", "mis-power-rr-weight",
                     "brdf-rr-albedo", "broken:cosine-as-uniform", "broken:no-cos", "broken:light-pdf-x2"]


# relative tolerance per (shortcut, dtype): the colour classes change only where the colour is
# applied (rounding: float64 ~1e-16 a sample; float32 ~1e-7). The chord mode makes the direction
# from s made unit in float64 (y must lie on the sphere) where the plain path takes s unit only to
# float32 precision (``Sampler.cosine_direction``): directions differ by ~1e-7, within the float32
# uniforms' resolution, and the radiance follows them only through a weight that reads the
# cosine (the cosine-as-uniform fault: ~1e-5 after tens of bounces); in float32 the distance of a
# grazing chord, |y - p| for points ~R from the centre, keeps ~eps R / t of relative error.
SHORTCUT_RTOL = {("classes", "float64"): 1e-14, ("classes", "float32"): 1e-6,
                 ("chord", "float64"): 1e-11, ("chord", "float32"): 1e-3}


@pytest.mark.parametrize("scene_name", ["sphere-light-plane", "disk-light-plane", "small-plane", "closed-furnace-0.5",
                                        "closed-furnace-0.9"])
def test_colour_classes_and_chord_mode_give_the_same_samples(scene_name):
    """The kernel's shortcuts (one radiance row per colour class; in the enclosure, the next
    vertex y = c + R s in place of tracing normalize(n + s)) use the same random numbers as
    the plain computation (three channels, every ray intersected), so the same paths carry
    radiance and every path's radiance agrees to the rounding above, for the estimators and
    the faults they touch. In one pool (4096 paths), and in pools of 256, which on the small
    plane admit camera rays beside paths already under way (where a camera ray's class is
    marked among other paths)."""
    for v, chunk in [(v, 1 << 15) for v in SHORTCUT_VARIANTS] + [("mis-power", 256), ("light", 256)]:
        for dtype in ("float64", "float32"):
            short, a = _samples(scene_name, v, dtype, True, chunk)
            plain, b = _samples(scene_name, v, dtype, False, chunk)
            assert plain.nc == 3 and plain.palette is None and not plain.chord
            kind = "chord" if short.chord else "classes"
            assert short.nc == 1 and short.palette is not None, (scene_name, v)
            assert np.count_nonzero(b) > 100, (scene_name, v)
            assert np.array_equal(a != 0, b != 0), (scene_name, v, dtype)
            # (the no-cos fault's infinite variance overflows float32 on some paths: where the
            # colour is applied, per channel in float32 or to the sums in float64, moves that edge)
            fin = np.isfinite(a) & np.isfinite(b)
            assert np.mean(~fin) <= (0.01 if v == "broken:no-cos" and dtype == "float32" else 0), (scene_name, v)
            rtol = SHORTCUT_RTOL[kind, dtype]
            if kind == "chord" and dtype == "float64" and v == "broken:cosine-as-uniform":
                rtol = 1e-4
            np.testing.assert_allclose(a[fin], b[fin], rtol=rtol, atol=0, err_msg=f"{scene_name} {v} {dtype}")


def test_which_scenes_take_which_shortcut():
    def tracer(s, v="mis-power"):
        return FastTracer(compile_scene(s), get_variant(v))
    # a tinted plane under black lights of one colour: two classes, a camera ray on the plane
    for name in ("sphere-light-plane", "disk-light-plane"):
        t = tracer(A.get(name).scene(8, 8))
        assert t.tinted == 0 and t.palette.shape == (2, 3) and not t.chord
        np.testing.assert_allclose(t.palette[1] / t.palette[0], np.array(A.catalogue.PLANE_ALBEDO) / 0.8)
    # three light colours: no classes
    assert tracer(A.get("rect-lights-plane").scene(8, 8)).palette is None
    # a second surface with an albedo (the sphere light made grey Lambertian): a path may hold
    # two coloured vertices, so no classes
    s = A.get("sphere-light-plane").scene(8, 8)
    plane, light = s.objects
    s2 = dataclasses.replace(s, objects=(plane, dataclasses.replace(light, material=Lambertian((0.5, 0.5, 0.5)))))
    assert tracer(s2).palette is None and tracer(s2).nc == 3
    # chord mode: the enclosure with cosine sampling, not with uniform directions
    c = A.get("closed-furnace-0.5").scene(8, 8)
    assert tracer(c).chord and not tracer(c, "uniform").chord and tracer(c).palette.shape == (1, 3)
    # and there constant light terms, but for the fault that weights directions by their cosine
    assert tracer(c).shortcuts == ("classes", "chord", "constant light terms")
    assert tracer(c, "broken:cosine-as-uniform").shortcuts == ("classes", "chord")
    assert tracer(c, "uniform").shortcuts == ("classes",)
    assert tracer(A.get("sphere-light-plane").scene(8, 8)).shortcuts == ("classes", "dark pixels")
    assert tracer(A.get("rect-lights-plane").scene(8, 8)).shortcuts == ("dark pixels",)
    assert FastTracer(compile_scene(c), get_variant("mis-power"), shortcuts=False).shortcuts == ()


def _footprint_rays(cam, pixels, per=64, seed=0):
    """Rays (3, n) through the footprints of ``pixels``: ``per`` each, the four corners (the
    last float below 1 for the far edges) and uniform offsets."""
    rng = np.random.default_rng(seed)
    rows, cols = np.divmod(np.repeat(pixels, per), cam.width)
    u, v = rng.random((2, rows.size))
    top = np.nextafter(1.0, 0.0)
    for k, (a, b) in enumerate(((0.0, 0.0), (top, 0.0), (0.0, top), (top, top))):
        u[k::per], v[k::per] = a, b
    return np.ascontiguousarray(cam.directions(rows, cols, u, v).T)


def _footprint_hits(s):
    """The compiled scene and, per pixel, whether any of 64 rays through its footprint meets a
    shape (the kernel's float64 closest hit)."""
    C = compile_scene(s)
    every = np.arange(s.camera.width * s.camera.height)
    o = np.asarray(s.camera.origin, float)[:, None]
    t = Geometry(C, np.float64, 1.0).intersect(o, _footprint_rays(s.camera, every), 0.0).t
    return C, np.isfinite(t).reshape(-1, 64).any(axis=1)


@pytest.mark.parametrize("scene_name", ["sphere-light-plane", "disk-light-plane", "rect-lights-plane", "small-plane",
                                        "tilted-small-plane"])
def test_dark_pixels_see_nothing_and_are_most_of_what_sees_nothing(scene_name):
    """The pixels the kernel skips (``FastTracer.dark``): no ray through their footprint, corners
    included, meets a shape (the kernel's float64 closest hit); and of the pixels with no such
    ray among 64, at most 2% are not marked dark (the test is conservative by a margin, not
    vacuous: on these scenes 40-99% of the pixels are dark)."""
    s = _small_plane() if "small-plane" in scene_name else A.get(scene_name).scene(48, 32)
    if scene_name == "tilted-small-plane":
        plane, light = s.objects
        tilted = Rectangle((-0.15, -0.15, 0.0), (0.3, 0.0, 0.1), (0.0, 0.25, 0.05))   # edges not orthogonal
        s = dataclasses.replace(s, objects=(dataclasses.replace(plane, shape=tilted), light))
    C, hit = _footprint_hits(s)
    dark = FastTracer(C, get_variant("mis-power")).dark
    assert not (hit & dark).any(), np.flatnonzero(hit & dark)
    assert 0.4 <= dark.mean() and np.count_nonzero(~hit & ~dark) <= 0.02 * hit.size, (dark.mean(), (~hit & ~dark).sum())


def test_dark_pixels_planted_faults_are_seen(monkeypatch):
    """The check above fails on a pixel test that forgets the footprint (the centre ray alone:
    some pixel's centre misses every shape while a ray through its corner meets one) and on one
    that takes a parallelogram's edges for orthogonal (its coordinates as projections on the
    edges, not the dual basis)."""
    import estimators.film as F
    s = A.get("sphere-light-plane").scene(48, 32)
    C, hit = _footprint_hits(s)
    cam = s.camera
    every = np.arange(cam.width * cam.height)
    centre = np.ascontiguousarray(cam.directions(*np.divmod(every, cam.width), np.full(every.size, 0.5),
                                                 np.full(every.size, 0.5)).T)
    centre_misses = ~np.isfinite(Geometry(C, np.float64, 1.0).intersect(
        np.asarray(cam.origin, float)[:, None], centre, 0.0).t)
    assert (hit & centre_misses).any()
    plane, light = s.objects
    slanted = Rectangle((-1.2, -1.0, 0.0), (1.2, 0.0, 0.0), (1.0, 1.6, 0.0))       # a parallelogram
    s2 = dataclasses.replace(s, objects=(dataclasses.replace(plane, shape=slanted), light))
    C2, hit2 = _footprint_hits(s2)
    shapes = ([(C2.sph_c[0], C2.sph_r[0])], [(C2.rect_c[0], C2.rect_e0[0], C2.rect_e1[0])])
    right = F.dark_pixels(cam, *shapes)
    assert not (hit2 & right).any()
    monkeypatch.setattr(F.np.linalg, "inv", lambda m: np.diag(1.0 / np.diag(m)))   # the planted fault
    wrong = F.dark_pixels(cam, *shapes)
    assert (hit2 & wrong).any()


@pytest.mark.parametrize("kernel", ["fast", "general"])
def test_dark_pixels_are_skipped_and_their_sums_are_zero(kernel):
    """render_sums traces no path through a dark pixel: its sums are 0, and the audit's first
    position of a sample maps through the pixels traced. (That the other pixels keep their
    distribution is the statistical tests' above: ``render_stack`` renders through render_sums,
    so the fast kernel is checked against the closed forms and the general loop with its dark
    pixels skipped.)"""
    from estimators.render import SampleAudit, render_sums, tracer_for
    s = A.get("sphere-light-plane").scene(32, 24)
    cfg = get_variant("mis-power").replace(kernel=kernel)
    dark = tracer_for(s, cfg).dark.reshape(24, 32)
    s1, s2, s3, audit, _, ran = render_sums(s, cfg, 16, 3)
    assert ran == kernel and np.all(s1[dark] == 0) and np.all(s2[dark] == 0) and audit.nonfinite == 0
    assert 0.3 < dark.mean() < 0.7 and (s1[~dark].sum(-1) > 0).mean() > 0.9
    a = SampleAudit(10.0)
    L = np.zeros((1, 6))
    L[0, 3] = np.nan
    a.add(L, 0, 2, 32, pixels=np.array([5, 40, 77]))
    assert a.first["nonfinite"] == (1, 8, 1)           # pixel 40 = row 1, column 8, its second sample


def test_memory_is_bounded_by_windows():
    import tracemalloc
    s = A.get("sphere-light-plane").scene(16, 16)
    r = ReferenceRenderer("mis-power", kernel="fast")
    tracemalloc.start()
    r.render(s, 4000, 0)                     # 1M paths in two windows of 2^19
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # a window: radiance 3 x 2^19 doubles (12 MB) plus a pool of at most 2 x 2^15 paths of
    # 14 rows, and temporaries; nothing grows with the number of windows
    assert peak < 96 * 2**20, peak


# ---- the kernel's own samplers, drawn from float32 uniforms in both dtypes
DTYPES = ("float64", "float32")
SAMPLER_TESTS = 2 * len(DTYPES)   # the two chi-square tests below, each in both dtypes: one family at 1%
SAMPLER_ALPHA = 0.01 / SAMPLER_TESTS   # (Bonferroni)


def _kernel(dtype):
    from estimators.fast import FastTracer
    C = compile_scene(A.get("closed-furnace-0.5").scene(4, 4))
    return FastTracer(C, get_variant("mis-power").replace(dtype=dtype))


def _u32(kern, seed, n=200_000):
    return kern.sampler.uniform(np.random.Generator(np.random.SFC64(seed)), 2, n, single=True)


@pytest.mark.parametrize("dtype", DTYPES)
def test_unit_sphere_sampler_is_uniform_and_unit(dtype):
    from harness.stats import gof
    kern = _kernel(dtype)
    u = _u32(kern, 11)
    assert u.dtype == np.float32 and u.min() >= 0 and u.max() < 1
    s = kern.sampler.unit_sphere(u[0], u[1])
    assert s.dtype == np.dtype(dtype)
    # float64: unit to ~1e-13 (first-order renormalisation of a float32 vector); float32: to its rounding
    np.testing.assert_allclose(np.einsum("ij,ij->j", s, s), 1.0, rtol=1e-12 if dtype == "float64" else 1e-6)
    r = gof.chi2_gof(s.T.astype(np.float64), lambda w: np.full(len(w), 1 / (4 * np.pi)), gof.SphereDomain(),
                     SAMPLER_ALPHA, res=(40, 80))
    assert r.passed, r.message


@pytest.mark.parametrize("dtype", DTYPES)
def test_cosine_direction_sampler_matches_its_pdf_and_cosine(dtype):
    """normalize(n + s) is cosine-distributed about n (chi-square in n's frame), and the cosine it
    returns -- the pdf's argument in the MIS weights -- is the float64 direction's own."""
    from harness.stats import gof
    kern = _kernel(dtype)
    u = _u32(kern, 12)
    n_ = np.array([0.36, -0.48, 0.8])                      # a unit normal off the axes
    ng = np.repeat(n_[:, None], u.shape[1], axis=1).astype(dtype)
    d, cos, good = kern.sampler.cosine_direction(u[0], u[1], ng)
    assert good.all() and d.dtype == np.dtype(dtype)
    exact = n_ @ d.astype(np.float64)
    if dtype == "float64":
        np.testing.assert_allclose(cos, exact, rtol=1e-13)
    else:
        # |s + n| / 2 assumes |s| = 1; with |s|^2 = 1 + e it is off by e / (4 cos) to first order,
        # and e, the rounding of r, sin, cos and their products, stays within ~16 float32 eps
        assert np.max(np.abs(cos - exact) * exact) <= 4 * np.finfo(np.float32).eps
    np.testing.assert_allclose(np.einsum("ij,ij->j", d, d), 1.0, rtol=1e-14 if dtype == "float64" else 1e-6)
    # rotate into n's frame (n -> z) and test against cos / pi over the sphere
    t = np.cross(n_, [1.0, 0, 0])
    t /= np.linalg.norm(t)
    b = np.cross(n_, t)
    local = np.stack([t @ d, b @ d, n_ @ d], axis=1).astype(np.float64)
    r = gof.chi2_gof(local, lambda w: np.maximum(w[:, 2], 0) / np.pi, gof.SphereDomain(), SAMPLER_ALPHA, res=(40, 80))
    assert r.passed, r.message


def test_sampler_chi_square_fails_on_a_wrong_distribution():
    """The same chi-square check rejects the sampler's output against a wrong density (uniform
    instead of cosine), so its passing above means something."""
    from harness.stats import gof
    kern = _kernel("float64")
    u = _u32(kern, 13)
    d, _, _ = kern.sampler.cosine_direction(u[0], u[1], np.repeat(np.array([[0.0], [0.0], [1.0]]), u.shape[1], axis=1))
    r = gof.chi2_gof(d.T, lambda w: (w[:, 2] > 0) / (2 * np.pi), gof.SphereDomain(), SAMPLER_ALPHA, res=(40, 80))
    assert not r.passed


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_enclosure_chord_equals_the_general_far_root(dtype):
    """From a path vertex on the enclosing sphere the hit is the chord -2 (o - c).d; the general
    far root of the quadratic must give the same distance (to rounding)."""
    kern = _kernel(dtype)
    R = kern.geometry.shapes[0].r
    u = _u32(kern, 14, 10_000)
    o = kern.sampler.unit_sphere(u[0], u[1]) * R                      # vertices on the sphere
    w = _u32(kern, 15, 10_000)
    d, _, good = kern.sampler.cosine_direction(w[0], w[1], -o / R)    # into the sphere, about the inward normal
    t_chord, _, b = kern.geometry.intersect(o, d, kern.eps, on_enclosure=True)
    b = np.abs(b.astype(np.float64))                           # |(o - c).d|, c = 0
    t_root = kern.geometry.intersect(o, d, kern.eps, on_enclosure=False).t
    # the two differ by the origin's radius defect: the root solves for |o|^2 - R^2 = cc (its
    # rounding included, a few eps R^2), and dt = cc / (2 |b|) to first order; plus rounding
    eps = np.finfo(dtype).eps
    oo = o.astype(np.float64)
    cc = np.abs(np.einsum("ij,ij->j", oo, oo) - R * R) + 4 * eps * R * R
    bound = cc / np.maximum(b, 1e-300) + 4 * eps * R
    assert good.all()
    assert np.all(np.abs(t_chord.astype(np.float64) - t_root) <= bound)
    # and the bound is not vacuous: most chords agree with the root to a few eps of their length
    assert np.median(np.abs(t_chord - t_root) / t_chord) < 8 * eps


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("radius", [1.0, 0.4])
def test_sphere_light_point_and_cosine(dtype, radius):
    """A point sampled on a sphere light lies on it, and the cosine it reports is that of the
    light's normal at the point towards the shading point (for a unit radius off the origin,
    moving the point once moved the normal with it, in float32)."""
    from estimators.fast import FastTracer
    C = compile_scene(A.get("sphere-light-plane").scene(4, 4))
    kern = FastTracer(C, get_variant("mis-power").replace(dtype=dtype))
    c = np.array([0.3, -0.2, 3.0])
    Ld = kern.lights.light_data[0]._replace(c=c.astype(dtype), r=radius, off_origin=True)
    u = _u32(kern, 16, 20_000)
    p = np.zeros((3, u.shape[1]), dtype)
    y, v, cyd = kern.lights.area_point(Ld, p, u[0], u[1])
    y64 = y.astype(np.float64)
    tol = 1e-12 if dtype == "float64" else 1e-5
    np.testing.assert_allclose(np.linalg.norm(y64 - c[:, None], axis=0), radius, rtol=tol)
    np.testing.assert_allclose(v, y - p, rtol=tol)
    # outward normal (y - c) / r, facing p = 0: cos_y |v| = -(y - c) / r . v
    want = -np.einsum("ij,ij->j", (y64 - c[:, None]) / radius, v.astype(np.float64))
    np.testing.assert_allclose(cyd, want, rtol=tol, atol=tol)


def test_the_chord_modes_light_terms_are_the_constants_it_uses():
    """In the enclosure's chord mode light sampling's G / p_l is the constant A / (4 R^2) and a
    BSDF hit's MIS ratio p_l / p_b the constant K (``FastTracer.lean``): from the explicit terms
    of 50,000 pairs of points on the sphere (the same uniforms), to rounding, up to the
    cancellation of light points y near p."""
    kern = _kernel("float64")
    assert kern.chord and kern.lean
    R = kern.geometry.shapes[0].r
    u = _u32(kern, 17, 50_000)
    p = kern.sampler.unit_sphere(u[0], u[1]) * R
    ng = -p / R
    w = _u32(kern, 18, 50_000)
    Ld = kern.lights.light_data[0]
    y, nv, cyd, inv2 = kern.lights.area_terms(Ld, p, ng, w[0], w[1])
    far = inv2 < (1e-3 * R) ** -2                               # (all but ~1e-7 of the samples)
    assert far.mean() > 0.999
    assert (nv[far] > 0).all() and (cyd[far] > 0).all()         # every point of the sphere sees every other
    G = nv * cyd * inv2 * inv2 * Ld.area
    # relative error ~ eps R^2 / |v|^2 <= 2.2e-10 for |v| > 1e-3 R
    np.testing.assert_allclose(G[far], kern._chord_g, rtol=1e-9)
    t = 1 / np.sqrt(inv2)                                       # the chord p -> y, its cosines t / 2R
    cos = t / (2 * R)
    np.testing.assert_allclose(nv / t, cos, rtol=1e-9)
    r = kern.lights.pdf_at_hit(0, p, t, cos) / (cos / np.pi)    # p_l / p_b, q = 1
    np.testing.assert_allclose(r[far], kern._chord_k, rtol=1e-9)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("scene_name", ["sphere-light-plane", "rect-lights-plane", "disk-light-plane"])
def test_a_plane_seen_from_its_back_renders_bit_for_bit_as_from_its_front(scene_name, dtype):
    # the plane's edges swapped turn its normal away from the camera: every hit on it is on its back,
    # where a Lambertian surface's shading normal is turned towards the ray (the bounce's one-object
    # normal, a (3, 1) column, becomes a block to turn), and every sample is the front's to the bit
    # (the hit's t flips sign twice, the turned normal is the front's). Every hit here is on the
    # back, so this sees a normal left unturned (planted: 6 of 6 fail), not one turned for every
    # path where only some face away
    from estimators.render import render_sums
    s = A.get(scene_name).scene(16, 16)
    back = dataclasses.replace(s, objects=tuple(
        dataclasses.replace(o, shape=Rectangle(o.shape.corner, o.shape.edge1, o.shape.edge0))
        if o.shape.kind == "rectangle" and o.emitter is None else o for o in s.objects))
    assert any((o.shape.normal != p.shape.normal).any() for o, p in zip(s.objects, back.objects))
    for v in ("mis-power", "uniform", "light"):
        cfg = get_variant(v).replace(dtype=dtype)
        front, behind = render_sums(s, cfg, 8, 3), render_sums(back, cfg, 8, 3)
        assert front[5] == behind[5] == "fast"
        assert front[0].sum() > 0
        for a, b in zip(front[:3], behind[:3]):
            assert a.tobytes() == b.tobytes(), (scene_name, v, dtype)
