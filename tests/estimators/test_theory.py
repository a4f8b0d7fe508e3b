"""What estimators.theory derives from a scene's structure, held against renders.

``exact`` (zero variance) must agree with the zero-variance check on our
tracer's own batches, both ways: where theory says exact the check passes,
where it does not the renders have spread and the check fails. ``single_bounce``
must agree with paths cut after one scattering: unbiased where theory says one
bounce settles the answer, biased where it does not.
"""
import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes.model import Environment, Lambertian, Mirror, Mixture, Object, Scene, Sphere
from estimators import get_variant
from estimators.theory import exact, single_bounce
from harness.stats import checks

CASES = [  # (scene, variant, options): theory's answer is checked against the renders below
    ("open-furnace-diffuse", "brdf-nrr", {}), ("mixture-furnace", "brdf-nrr", {}),
    ("dielectric-furnace", "brdf-nrr", {}), ("mirror-furnace", "mis-power", {}),
    ("closed-furnace-0.5", "brdf-nrr", {"max_depth": 6}), ("closed-furnace-0.5", "light-nrr", {"max_depth": 6}),
    ("closed-furnace-0.9", "mis-balance-nrr", {"max_depth": 6}),
    # not exact:
    ("phong-furnace", "brdf-nrr", {}), ("ggx-furnace", "brdf-nrr", {}), ("open-furnace-diffuse", "light-nrr", {}),
    ("open-furnace-diffuse", "uniform-nrr", {}), ("mirror-furnace", "brdf-rr-albedo", {"rr": "throughput", "rr_depth": 1}),
    ("closed-furnace-0.5", "uniform-nrr", {"max_depth": 6}), ("closed-furnace-0.5", "brdf-rr-albedo", {}),
]


@pytest.mark.parametrize("scene,variant,opts", CASES, ids=[f"{s}/{v}" for s, v, _ in CASES])
def test_exactness_agrees_with_the_zero_variance_check(scene, variant, opts, render_stack):
    from harness.suite import reference_for
    cfg = get_variant(variant).replace(**opts)
    theory = exact(A.get(scene).scene(), cfg)[0]
    e, s, st = render_stack(variant, scene, B=3, spp=8, size=6, **opts)
    ref = reference_for(e, s, cfg)
    z = checks.zero_variance(st.means, st.variances, ref.value, ref.mask)
    assert z.passed == theory, (theory, z.message)


def test_exactness_needs_a_deterministic_weight():
    """A mixture whose components reflect differently is not exact (the pick changes the weight);
    with equal reflectances it is."""
    cfg = get_variant("brdf-nrr")

    def furnace(mat):
        cam = A.get("mixture-furnace").scene(4, 4).camera
        return Scene(cam, (Object(Sphere((0, 0, 0), 1.0), mat),), Environment((1.0, 1.0, 1.0)))
    same = Mixture((Lambertian((0.5,) * 3), Mirror((0.5,) * 3)), (0.6, 0.4))
    diff = Mixture((Lambertian((0.5,) * 3), Mirror((0.9,) * 3)), (0.6, 0.4))
    absorbing = Mixture((Lambertian((0.5,) * 3), Mirror((0.5,) * 3)), (0.5, 0.4))
    assert exact(furnace(same), cfg)[0]
    assert not exact(furnace(diff), cfg)[0] and not exact(furnace(absorbing), cfg)[0]


@pytest.mark.parametrize("name", A.names())
def test_single_bounce_agrees_with_paths_cut_after_one_scattering(name, render_stack):
    """MIS without RR, cut at the second vertex (the first scattering's light and its BSDF
    ray's hit): unbiased against the full closed form exactly where theory says one bounce
    settles it. One t test per scene at 1% / 13 (Bonferroni: 1% family-wise over the catalogue);
    the scenes that need more bounces are biased by percents to tens of percents, so a wrong
    answer of theory either way fails."""
    e = A.get(name)
    one = single_bounce(e.scene())
    _, s, st = render_stack("mis-power-nrr", name, B=8, spp=16, size=6, max_depth=2)
    ref = e.reference(s, "box")               # the full answer, not the truncated one
    g = checks.global_mean_test(st.means, ref.value, ref.mask, 0.01 / len(A.names()))
    assert np.isfinite(g.statistic)
    assert g.passed == one, g.message
