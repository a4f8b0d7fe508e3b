"""The Python API (furnace.validate) and the pytest plugin, as a renderer author uses them."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import analytic_scenes as A
import furnace
from harness.errors import FurnaceError

pytest_plugins = ["pytester"]
EXAMPLE = Path(__file__).parents[2] / "docs" / "example_test_renderer.py"


def _closed_form_plus_noise(gain=1.0):
    def render(scene, spp, seed):
        e = next(A.get(n) for n in A.names() if A.get(n).scene(scene.camera.width, scene.camera.height) == scene)
        ref = e.reference(scene).value
        rng = np.random.default_rng(seed)
        return gain * (ref + rng.normal(0.0, 0.2, ref.shape) * np.maximum(ref, 0.05) / np.sqrt(spp))
    return render


def test_validate_passes_a_correct_renderer_and_fails_a_biased_one(tmp_path):
    scenes = ["closed-furnace-0.9", "sphere-light-plane"]
    good = furnace.validate(_closed_form_plus_noise(), scenes, store=tmp_path, independent_pixels=True)
    assert good.passed and good.exit_code == 0 and good.verified
    assert {r.case.split(" / ")[0] for r in good.rows} == set(scenes)
    bad = furnace.validate(_closed_form_plus_noise(1.03), scenes, store=tmp_path)
    assert not bad.passed and bad.exit_code == 1
    text = bad.summary()
    assert "FAIL" in text and "relative bias +0.03" in text and "detectable bias" in text
    # the files of the CLI: strict JSON, JUnit, the HTML report
    d = json.loads(bad.write_json(tmp_path / "v.json").read_text())
    assert d["passed"] is False and any(r["status"] == "FAIL" for r in d["results"])
    assert "<failure" in bad.write_junit(tmp_path / "v.xml").read_text()
    assert bad.write_report(tmp_path / "report").name == "index.html"
    assert bad.run_id in [r["run_id"] for r in bad.store.runs()]


def test_validate_takes_an_object_with_render_and_a_scene_object(tmp_path):
    class MyRenderer:                      # an object with render(); here our tracer in disguise
        def __init__(self, gain):
            self.gain = gain
            from harness.renderers import make_renderer
            self.inner = make_renderer("reference:brdf")

        def render(self, scene, spp, seed):
            return self.gain * self.inner.render(scene, spp, seed).mean

    base = A.get("sphere-light-plane").scene(16, 12)
    mine = A.Scene(base.camera, base.objects + (A.Object(A.Sphere((0.6, 0.3, 0.4), 0.4), A.Lambertian((0.8, 0.3, 0.2))),))
    ok = furnace.validate(MyRenderer(1.0), {"two-spheres": mine}, store=tmp_path)
    assert ok.passed and ok.verified, ok.summary()
    welch = [r for r in ok.rows if r.check.name == "welch-image-mean"]
    assert welch and "user:two-spheres" in welch[0].case and "reference:mis-power" in welch[0].case
    bad = furnace.validate(MyRenderer(1.03), {"two-spheres": mine}, store=tmp_path)
    assert any(r.status == "FAIL" and r.check.name == "welch-image-mean" for r in bad.rows)


@pytest.mark.parametrize("kw, msg", [
    ({"checks": ["variance-of-nothing"]}, "checks: unknown"),
    ({"scenes": [42]}, "expected catalogue names or Scene objects"),
    ({"scenes": ["no-such-scene"]}, "unknown scene"),
    ({"alpha": 2.0}, "alpha must be in"),
    ({"against": "pbrt"}, "against must be one of"),
])
def test_validate_refuses_bad_arguments_before_rendering(tmp_path, kw, msg):
    kw = {"scenes": ["closed-furnace-0.5"], **kw}
    with pytest.raises(FurnaceError, match=msg):
        furnace.validate(_closed_form_plus_noise(), store=tmp_path, **kw)
    with pytest.raises(FurnaceError, match="no render"):
        furnace.validate(object(), ["closed-furnace-0.5"], store=tmp_path)


def test_the_documented_example_passes_for_a_correct_renderer_in_its_own_pytest(pytester):
    shutil.copy(EXAMPLE, pytester.path / "test_example.py")
    res = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-q")
    res.assert_outcomes(passed=6)
    assert "test_unbiased[closed-furnace-0.9]" in "\n".join(pytester.runpytest_subprocess(
        "--collect-only", "-q", "-p", "no:cacheprovider").outlines)


def test_the_documented_example_fails_for_a_biased_renderer_and_says_where(pytester):
    src = EXAMPLE.read_text().replace("DIVIDE_BY_SURVIVAL = True", "DIVIDE_BY_SURVIVAL = False")
    assert "DIVIDE_BY_SURVIVAL = False" in src
    (pytester.path / "test_example.py").write_text(src)
    res = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-q")
    res.assert_outcomes(passed=1, failed=5)       # only the test without roulette is unaffected
    out = "\n".join(res.outlines)
    for piece in ("FurnaceAssertionError: assert_unbiased on closed-furnace-0.9: FAILED", "image-mean; statistic",
                  "p (Holm)", "relative bias -0.4", "detectable bias", "z-map ", ".exr",
                  "assert_variance on closed-furnace-0.9 against brdf-rr-albedo: FAILED"):
        assert piece in out, piece


def test_the_scene_marker_and_option_choose_the_scenes(pytester):
    pytester.makepyfile("""
        import pytest
        def test_all(furnace_scene):
            assert isinstance(furnace_scene, str)
        @pytest.mark.furnace_scenes("mirror-furnace")
        def test_one(furnace_scene):
            assert furnace_scene == "mirror-furnace"
    """)
    res = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-q", "--furnace-scenes", "closed-furnace-0.5,ggx-furnace")
    res.assert_outcomes(passed=3)
    res = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-q", "--furnace-scenes", "no-such")
    assert res.ret != 0 and "unknown scene 'no-such'" in "\n".join(res.outlines + res.errlines)


def test_validate_takes_the_renderers_pixel_filter(tmp_path, monkeypatch):
    from pathlib import Path
    monkeypatch.syspath_prepend(str(Path(__file__).parents[1] / "fixtures"))
    import toy_renderers
    ok = furnace.validate(toy_renderers.gaussian, ["sphere-light-plane"], pixel_filter="gaussian:0.5", store=tmp_path)
    assert ok.passed and ok.verified
    bad = furnace.validate(toy_renderers.gaussian, ["sphere-light-plane"], store=tmp_path)
    assert not bad.passed and "--pixel-filter" in bad.summary()
