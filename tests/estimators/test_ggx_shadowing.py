"""GGX with height-correlated Smith shadowing (Cycles' convention) and with Schlick's shadowing
(LuxCore's metal2) in our tracer: the scene's own convention passes its closed form, another
convention is caught."""
from dataclasses import replace

import furnace


def _tracer_with(shadowing):
    """Our tracer's BSDF sampling, rendering the scene with the GGX convention ``shadowing``."""
    from harness.renderers import make_renderer
    inner = make_renderer("reference:brdf")

    def render(scene, spp, seed):
        objs = tuple(replace(o, material=replace(o.material, shadowing=shadowing))
                     if o.material.kind == "roughconductor" else o for o in scene.objects)
        return inner.render(replace(scene, objects=objs), spp, seed).mean
    return render


def test_height_correlated_ggx_passes_and_the_separable_one_is_caught(tmp_path):
    kw = dict(store=tmp_path, target_bias=3e-4, independent_pixels=True)
    ok = furnace.validate(_tracer_with("correlated"), ["ggx-correlated-furnace"], **kw)
    assert ok.passed and ok.verified, ok.summary()
    bad = furnace.validate(_tracer_with("separable"), ["ggx-correlated-furnace"], **kw)
    # the separable G2 is smaller away from normal incidence, by 1% at mu = 0.5 and 7% at mu = 0.05
    # but by only 0.06-0.09% on this image's mean: the grazing pixels show it, and the image mean's
    # own test, its spread pooled over the independent pixels, detects it (t ~ -5 at target 3e-4;
    # the case then stops at that look, before the pixel tests have their samples)
    assert not bad.passed, bad.summary()
    failed = {r.check.name for r in bad.rows if r.status == "FAIL"}
    mean = next(r for r in bad.rows if r.check.name == "image-mean")
    assert failed & {"pixels-chi2", "image-mean"} and mean.check.ci[1] < 0, bad.summary()


def test_schlick_shadowed_ggx_passes_and_the_smith_one_is_caught(tmp_path):
    kw = dict(store=tmp_path, target_bias=1e-3, independent_pixels=True)
    ok = furnace.validate(_tracer_with("schlick"), ["schlick-furnace"], **kw)
    assert ok.passed and ok.verified, ok.summary()
    bad = furnace.validate(_tracer_with("separable"), ["schlick-furnace"], **kw)
    assert not bad.passed, bad.summary()
