"""The reference tracer through ``render(scene, spp, seed)``.

The unbiasedness matrix runs every variant on every scene where it applies
and has finite variance, then decides with Holm at a family-wise 1%: one
statistical decision for the whole matrix, not hundreds of separate 1% bets.
"""
import math
import tracemalloc

import numpy as np
import pytest

import analytic_scenes as A
from estimators import applicable, get_variant, variant_names
from estimators.theory import finite_variance
from estimators.variants import BROKEN
from harness.stats import checks, multiple
from harness.renderers.reference import ReferenceRenderer
from harness.suite import reference_for

FAMILY_ALPHA = 0.01


def _cases(scenes, variants):
    out = []
    for sc in scenes:
        e = A.get(sc)
        s = e.scene(8, 8)
        closed = any(o.shape.kind == "sphere" and o.shape.inward for o in s.objects)
        for v in variants:
            cfg = get_variant(v)
            if cfg.rr == "none" and closed and e.truncated is None:
                continue
            if applicable(s, cfg)[0] and finite_variance(s, cfg)[0]:
                out.append((sc, v))
    return out


def _matrix(_stack, cases, B, spp, seed0):
    ps, labels = [], []
    for sc, v in cases:
        kw = {}
        if get_variant(v).rr == "none" and sc.startswith("closed-furnace"):
            kw = {"max_depth": 12}          # truncation is tested against the truncated closed form
        e, s, st = _stack(v, sc, B=B, spp=spp, seed0=seed0, **kw)
        ref = reference_for(e, s, get_variant(v).replace(**kw))
        assert st.nonfinite == 0, (sc, v)
        g = checks.global_mean_test(st.means, ref.value, ref.mask, FAMILY_ALPHA)
        # which pixels have near-normal batch means is decided on an independent, larger pilot
        _, _, pilot = _stack(v, sc, B=2, spp=16 * spp, seed0=seed0 + 10**6, **kw)
        ps.append(g.p_value)
        labels.append(f"{sc}/{v}/image-mean: {g.message}")
        if checks.pixel_skew_ok(pilot.skewness, st.n * st.spp)[0]:
            testable = checks.testable_pixels(pilot.means, ref.value, ref.mask, pilot.variances, spp)
            chi, _ = checks.pixel_tests(st.means, ref.value, ref.mask, FAMILY_ALPHA, testable=testable)
            ps.append(chi.p_value)
            labels.append(f"{sc}/{v}/pixels: {chi.message}")
    reject, adj = multiple.holm(ps, FAMILY_ALPHA)
    return [f"{lab} (Holm p {a:.2g})" for lab, r, a in zip(labels, reject, adj) if r]


QUICK_SCENES = ["open-furnace-diffuse", "closed-furnace-0.5", "dielectric-furnace", "mixture-furnace",
                "ggx-furnace", "rect-lights-plane", "sphere-light-plane", "point-light-sphere"]
QUICK_VARIANTS = ["uniform", "brdf", "light", "mis-balance", "mis-power", "brdf-rr-albedo", "uniform-rr-weight",
                  "light-uniform-pick", "mis-balance-all-lights", "mis-power-solid-angle", "mis-balance-no-rr-in-mis",
                  "mis-power-rr-weight"]


def test_variants_are_unbiased_quick_matrix(render_stack):
    failures = _matrix(render_stack, _cases(QUICK_SCENES, QUICK_VARIANTS), B=10, spp=32, seed0=1000)
    assert not failures, "\n".join(failures)


@pytest.mark.slow
def test_every_variant_unbiased_on_every_applicable_scene(render_stack):
    failures = _matrix(render_stack, _cases(A.names(), variant_names()), B=16, spp=32, seed0=5000)
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("fault", list(BROKEN))
def test_broken_variants_are_caught(fault, render_stack):
    # each fault on the first scene it is known to bias (for these, the general loop's)
    e, s, st = render_stack(f"broken:{fault}", BROKEN[fault].targets[0], B=10, spp=16, seed0=77)
    ref = e.reference(s, "box")
    g = checks.global_mean_test(st.means, ref.value, ref.mask, FAMILY_ALPHA)
    assert not g.passed, g.message


@pytest.mark.parametrize("kernel", ["general", "fast"])
def test_same_seed_same_image_different_seeds_independent(kernel):
    s = A.get("sphere-light-plane").scene(8, 8)
    r = ReferenceRenderer("mis-power", kernel=kernel)
    a, b, c = r.render(s, 8, 42), r.render(s, 8, 42), r.render(s, 8, 43)
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.second_moment, b.second_moment)
    assert not np.array_equal(a.mean, c.mean)
    # independence: the noise of renders with different seeds is uncorrelated. Noise is measured
    # from the closed form where there is one (outside the mask the reference is not exact, and
    # its error, common to every seed, would correlate them), summed over channels (the three
    # channels of a pixel are one random number), scaled to unit spread per pixel (so that a few
    # noisy pixels do not make the effective sample size small) and correlated about zero.
    ref = A.get("sphere-light-plane").reference(s, "box")

    def noise(seeds):
        return np.stack([(r.render(s, 4, k).mean - ref.value)[ref.mask].sum(axis=-1) for k in seeds])

    def corr(x, y):
        return float(x @ y) / math.sqrt(float(x @ x) * float(y @ y))

    ms = noise(range(40))
    sd = ms.std(axis=0, ddof=1)
    z = ms[:, sd > 0] / sd[sd > 0]
    x, y = z[0::2].ravel(), z[1::2].ravel()
    bound = 4 / math.sqrt(x.size)                  # 4 sigma of the correlation of independent pairs
    assert abs(corr(x, y)) < bound
    # and the statistic sees dependent streams: the same seeds again are correlated 1
    again = noise(range(0, 40, 2))[:, sd > 0] / sd[sd > 0]
    assert corr(x, again.ravel()) > 1 - 1e-9


@pytest.mark.parametrize("name", ["open-furnace-diffuse", "mirror-furnace", "dielectric-furnace", "mixture-furnace"])
def test_cosine_sampling_has_zero_variance_without_rr(name, render_stack):
    e, s, st = render_stack("brdf-nrr", name, B=4, spp=8)
    ref = e.reference(s, "box")
    z = checks.zero_variance(st.means, st.variances, ref.value, ref.mask)
    assert z.passed, z.message


def test_zero_variance_check_fails_with_rr(render_stack):
    e, s, st = render_stack("brdf-rr-albedo", "open-furnace-diffuse", B=4, spp=8)
    ref = e.reference(s, "box")
    assert not checks.zero_variance(st.means, st.variances, ref.value, ref.mask).passed


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("name", A.names())
def test_no_nan_or_inf_on_any_scene(name, dtype):
    s = A.get(name).scene(8, 8)
    for v in ["uniform", "brdf", "light", "mis-balance", "mis-power-solid-angle", "light-all-lights"]:
        cfg = get_variant(v)
        if not applicable(s, cfg)[0]:
            continue
        b = ReferenceRenderer(v, dtype=dtype).render(s, 8, 3)
        assert b.nonfinite == 0 and np.all(np.isfinite(b.mean)), (name, v, dtype)


def test_truncation_bias_matches_theory():
    # closed furnace without RR at max depth D: Le (1 - rho^D) / (1 - rho), zero variance
    e = A.get("closed-furnace-0.5")
    s = e.scene(4, 4)
    b = ReferenceRenderer("brdf-nrr", max_depth=3).render(s, 4, 1)
    np.testing.assert_allclose(b.mean, e.truncated(s, 3), rtol=1e-12)


@pytest.mark.parametrize("kernel", ["general", "fast"])
def test_a_kept_tracer_renders_as_a_fresh_one(kernel, monkeypatch):
    """render_sums keeps the tracers of recent (scene, config) pairs: a batch rendered after
    others, of the same and of other pairs, is bit for bit the batch a fresh tracer renders,
    its count of truncated paths included (brdf-nrr at a depth limit of 100 in the closed
    furnace, under a hard cap of 8 vertices: every path reaches the cap)."""
    from estimators import render as R
    monkeypatch.setattr("estimators.tracer.LOSSY_MAX_DEPTH", 8)
    monkeypatch.setattr(R._LOCAL, "tracers", {}, raising=False)     # (none made under the real cap)
    a, c = A.get("closed-furnace-0.5").scene(4, 4), A.get("sphere-light-plane").scene(5, 3)
    renders = [("brdf-nrr", a, 3), ("mis-power", c, 1), ("brdf-nrr", a, 4), ("mis-power", c, 2), ("mis-power", c, 1),
               ("brdf-nrr", a, 3)]

    def run(fresh):
        out = []
        for v, s, seed in renders:
            if fresh:
                R._LOCAL.tracers = {}
            b = ReferenceRenderer(v, kernel=kernel, max_depth=100).render(s, 4, seed)
            out.append((b.mean, b.second_moment, b.third_moment, b.meta["truncated_paths"], b.meta["samples"]))
        return out

    kept, fresh = run(False), run(True)
    assert kept[0][3] == 4 * 4 * 4 and kept[2][3] == kept[5][3] == kept[0][3]
    for x, y in zip(kept, fresh):
        assert all(np.array_equal(p, q) for p, q in zip(x[:3], y[:3])) and x[3:] == y[3:]
    assert np.array_equal(kept[1][0], kept[4][0]) and not np.array_equal(kept[1][0], kept[3][0])


def test_memory_is_bounded_by_chunks():
    s = A.get("open-furnace-diffuse").scene(16, 16)
    r = ReferenceRenderer("mis-power", chunk=1 << 14)
    tracemalloc.start()
    r.render(s, 1000, 0)                    # 256k paths in 16 chunks
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # a chunk of 2^14 paths uses ~ a few hundred bytes per path and per live array; the
    # image accumulators are 2 x H x W x 3 doubles: peak stays far below the 1e8-sample budget
    assert peak < 64 * 2**20, peak


def test_bad_config_and_unknown_variant():
    from estimators import ConfigError, UnknownVariantError
    with pytest.raises(ConfigError, match="rr_depth"):
        get_variant("brdf").replace(rr_depth=0)
    with pytest.raises(ConfigError, match="max_depth"):
        get_variant("brdf").replace(rr="none")
    with pytest.raises(UnknownVariantError, match="mis-power"):
        get_variant("mis-powr")
    with pytest.raises(ValueError, match="spp"):
        ReferenceRenderer("brdf").render(A.get("mirror-furnace").scene(4, 4), 0, 1)


def test_variance_check_on_tracer_output_passes_theory_and_fails_wrong_theory(render_stack):
    e, s, st = render_stack("uniform", "open-furnace-diffuse", B=16, spp=64, size=8, seed0=900)
    ref = e.reference(s, "box")
    right = e.variance("uniform", s)
    assert checks.variance_test(st.variances, right, ref.mask, FAMILY_ALPHA).passed
    wrong = e.variance("light", s)          # 5/3 (rho Le)^2 instead of 1/3: a wrong formula
    assert not checks.variance_test(st.variances, wrong, ref.mask, FAMILY_ALPHA).passed


def test_variance_ordering_on_tracer_output(render_stack):
    _, s, cos = render_stack("brdf-rr-albedo", "open-furnace-diffuse", B=12, spp=32, seed0=950)
    _, _, uni = render_stack("uniform-rr-albedo", "open-furnace-diffuse", B=12, spp=32, seed0=970)
    mask = A.get("open-furnace-diffuse").reference(s, "box").mask
    assert checks.variance_ordering(cos.variances, uni.variances, mask, FAMILY_ALPHA).passed
    assert not checks.variance_ordering(uni.variances, cos.variances, mask, FAMILY_ALPHA).passed
