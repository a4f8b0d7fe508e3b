"""One case builder and one settings object for ``furnace suite`` and ``furnace validate``."""
import pytest

from harness.errors import FurnaceError
from harness.renderers.spec import RendererSpec
from harness.suite import Settings, build_cases


def _cases(**kw):
    return build_cases(Settings(**kw)).cases


def test_suite_and_validate_build_the_same_cases_for_a_renderer():
    spec = RendererSpec.parse("mitsuba:path")
    a = _cases(command="suite", renderer=spec)
    b = _cases(command="validate", renderer=spec)
    import analytic_scenes as A
    assert a == b and len(a) == len(A.names()) == 15
    # phong has no Mitsuba BSDF, and Mitsuba's GGX has the separable G only (not the
    # height-correlated or Schlick's): skipped up front, with the reason, by both
    phong = [c for c in a if c.scene == "phong-furnace"]
    assert phong and "no Phong" in phong[0].skip
    for scene in ("ggx-correlated-furnace", "schlick-furnace"):
        hc = [c for c in a if c.scene == scene]
        assert hc and "separable Smith G only" in hc[0].skip
    assert all(not c.skip for c in a if c.scene not in ("phong-furnace", "ggx-correlated-furnace", "schlick-furnace"))


def test_integrator_rules_decide_skips_up_front():
    direct = {c.scene: c.skip for c in _cases(renderer="mitsuba:direct?bsdf_samples=0")}
    assert "needs more than one bounce" in direct["closed-furnace-0.5"]
    assert "needs more than one bounce" in direct["dielectric-furnace"]
    assert "delta (mirror) lobe" in direct["mirror-furnace"]
    assert direct["sphere-light-plane"] == ""
    pt = {c.scene: c.skip for c in _cases(renderer="mitsuba:ptracer")}
    assert "delta lobe" in pt["mirror-furnace"] and pt["closed-furnace-0.5"] == ""


def test_a_command_renderer_is_not_assumed_to_have_independent_pixels():
    cs = _cases(renderer="cmd:r {scene} {output}")
    assert cs and not any(c.independent_pixels for c in cs)
    cs = _cases(renderer=RendererSpec.parse("cmd:r {scene} {output}", independent_pixels=True))
    assert all(c.independent_pixels for c in cs)
    # a json scene file expresses every scene; Mitsuba XML cannot express Phong
    assert not any(c.skip for c in _cases(renderer=RendererSpec.parse("cmd:r {scene} {output}", scene_format="json")))


def test_reference_suite_theory_checks_and_comparisons():
    cs = build_cases(Settings(scenes=("open-furnace-diffuse",)))
    checks = {c.name: c.checks for c in cs.cases}
    assert checks["open-furnace-diffuse / brdf-nrr"] == ("zero-variance",)
    assert checks["open-furnace-diffuse / uniform"] == ("unbiased", "pixels", "variance")
    assert len(cs.pairs) == 1 and not cs.comparisons
    one = build_cases(Settings(renderer="reference:light", scenes=("disk-light-plane",), against="reference"))
    assert [c.name for c in one.cases] == ["disk-light-plane / light"] and len(one.comparisons) == 1


@pytest.mark.parametrize("kw,msg", [(dict(alpha=0.7), "alpha"), (dict(seed=-5), "seed must be an integer >= 0"),
                                    (dict(profile="huge"), "profile"), (dict(target_bias=0.0), "target bias"),
                                    (dict(tolerance=float("nan")), "tolerance"), (dict(against="pbrt"), "against"),
                                    (dict(scenes=("nope",)), "unknown scene 'nope'"),
                                    (dict(estimators=("mis-powr",)), "unknown estimator")])
def test_bad_settings_are_refused(kw, msg):
    with pytest.raises(FurnaceError, match=msg):
        build_cases(Settings(**kw))


def test_settings_key_is_what_changes_a_result():
    a = Settings(command="validate", renderer=RendererSpec.parse("cmd:r {scene} {output}", timeout=5.0))
    b = Settings(command="validate", renderer=RendererSpec.parse("cmd:r {scene} {output}", timeout=900.0))
    c = Settings(command="validate", renderer=RendererSpec.parse("cmd:r {scene} {output}", scene_format="json"))
    assert a.key() == b.key() != c.key()          # a longer time limit may resume a run
    assert Settings(seed=1).key() != Settings(seed=2).key()
    with pytest.raises(FurnaceError, match="--estimators applies to the reference tracer only"):
        build_cases(Settings(renderer="mitsuba", estimators=("light",)))


def test_the_renderers_spec_reaches_its_cases_whole():
    """A case keeps the spec it was built from (its planted gain, declared independence), not a
    spec re-read from the text."""
    spec = RendererSpec.parse("reference:light", gain=1.01)
    cs = _cases(renderer=spec, scenes=("disk-light-plane",))
    assert [c.spec.gain for c in cs] == [1.01]
    spec = RendererSpec.parse("cmd:r {scene} {output}", gain=1.02, independent_pixels=True)
    assert all(c.spec == spec for c in _cases(renderer=spec))


def test_a_second_renderer_that_cannot_express_a_scene_is_a_skip_not_a_failure():
    """--against mitsuba on a Phong scene: Mitsuba has no Phong BSDF, so the comparison is skipped
    with the reason before anything renders (it used to render and FAIL); and a scene the renderer
    under test skips renders nothing on the other side either."""
    cs = build_cases(Settings(renderer=RendererSpec.parse("reference:mis-power"), scenes=("phong-furnace",),
                              against="mitsuba"))
    (_, other), = cs.comparisons
    assert "no Phong BSDF" in other.skip
    cs = build_cases(Settings(renderer=RendererSpec.parse("mitsuba:direct"), scenes=("closed-furnace-0.5",),
                              against="reference"))
    (tested, other), = cs.comparisons
    assert tested.skip and other.skip.startswith("nothing to compare")
