"""Stress families: generated from the scene model, with closed forms read off the built scene
(they agree with the catalogue where a member is a catalogue scene, and a translated or scaled
scene keeps its image)."""
import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes.stress import FAMILIES, transform


def _ref(name, size=12):
    e = A.get(name)
    return e.reference(e.scene(size, size))


@pytest.mark.parametrize("member,catalogue", [("stress:translated@0", "sphere-light-plane"),
                                              ("stress:scaled@1", "sphere-light-plane"),
                                              ("stress:sphere-light-shrink@0.4", "sphere-light-plane"),
                                              ("stress:disk-light-shrink@0.5", "disk-light-plane"),
                                              ("stress:closed-furnace-albedo@0.99", "closed-furnace-0.99")])
def test_a_member_that_is_a_catalogue_scene_has_its_closed_form(member, catalogue):
    a, b = _ref(member), _ref(catalogue)
    assert np.array_equal(a.mask, b.mask)
    np.testing.assert_allclose(a.value[a.mask], b.value[b.mask], rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("member", ["stress:translated@1e7", "stress:translated@100000", "stress:scaled@0.0001",
                                    "stress:scaled@10000"])
def test_moving_or_scaling_the_scene_keeps_its_image(member):
    a, b = _ref(member), _ref("sphere-light-plane")
    assert np.array_equal(a.mask, b.mask)
    # float64 rounding of coordinates at 1e7 limits the agreement to ~1e-9
    np.testing.assert_allclose(a.value[a.mask], b.value[b.mask], rtol=1e-8)


def test_constant_power_keeps_the_irradiance_as_the_light_shrinks():
    base = _ref("stress:sphere-light-shrink@0.1")
    for r in (1e-2, 1e-3, 1e-5):
        a = _ref(f"stress:sphere-light-shrink@{r:g}")
        plane = a.mask & base.mask
        # E = pi Le sin^2 alpha cos theta with Le r^2 fixed: the same to O(r^2 / d^2)
        np.testing.assert_allclose(a.value[plane], base.value[plane], rtol=2e-2)


def test_every_family_says_what_it_sweeps_and_why():
    for f in FAMILIES.values():
        assert f.why and f.parameter and len(f.values) >= 3 and f.estimators
        for v in f.values:
            e = A.get(f.member_name(v))
            assert e.scene(4, 4).camera.width == 4


@pytest.mark.parametrize("name,msg", [("stress:nope@1", "unknown stress scene"), ("stress:translated@x", "not a number"),
                                      ("stress:translated", "unknown stress scene")])
def test_bad_member_names_are_one_line_errors(name, msg):
    with pytest.raises(A.UnknownSceneError, match=msg):
        A.get(name)


def test_transform_refuses_point_lights():
    with pytest.raises(ValueError, match="point lights"):
        transform(A.get("point-light-sphere").scene(), 2.0)
