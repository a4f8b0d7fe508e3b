"""LuxCoreRender behind the adapter protocol (needs pyluxcore: pip install -e '.[luxcore]').

What is decided before anything renders (options, skips, what each engine is judged against,
which engines are consistent) needs no LuxCore; the renders skip, saying so, where pyluxcore is
missing."""
import json

import numpy as np
import pytest

import analytic_scenes as A
from furnace.cli import main
from harness.renderers.luxcore import luxcore_available
from harness.renderers.spec import RendererSpec
from harness.suite import Settings, build_cases

needs_luxcore = pytest.mark.skipif(not luxcore_available(), reason="pyluxcore is not installed (pip install -e "
                                                                   "'.[luxcore]'): the LuxCore renders skip")


def _config(text):
    from harness.renderers.luxcore import LuxCoreRenderer
    return LuxCoreRenderer(RendererSpec.parse(text)).config


@pytest.mark.parametrize("spec, msg", [("luxcore?engine=pathocl", "engine must be one of"),
                                       ("luxcore?sampler=halton", "sampler must be one of"),
                                       ("luxcore?clampp=1", "LuxCore has no option 'clampp'"),
                                       ("luxcore?denoise=3", "must be true or false"),
                                       ("luxcore?filter=lanczos", "filter must be one of"),
                                       ("luxcore?maxdepth=0", "maxdepth must be in"),
                                       ("luxcore?segments=7", "segments must be an even number"),
                                       ("luxcore?lightstrategy=best", "lightstrategy must be one of")])
def test_bad_luxcore_options_are_one_line(tmp_path, capsys, spec, msg):
    assert main(["validate", "--renderer", spec, "--scenes", "closed-furnace-0.5", "--store", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@needs_luxcore
def test_clean_settings_by_default_and_every_property_by_its_own_name():
    cfg = _config("luxcore")
    assert cfg["renderengine.type"] == "PATHCPU" and cfg["sampler.type"] == "SOBOL"
    assert cfg["film.filter.type"] == "NONE"                      # the box over one pixel, splats too
    assert cfg["path.clamping.variance.maxvalue"] == 0.0          # no clamp
    assert cfg["sampler.sobol.adaptive.strength"] == 0.0          # no adaptive sampling
    assert cfg["path.pathdepth.total"] == cfg["path.pathdepth.diffuse"] == 2000
    assert (cfg["path.russianroulette.depth"], cfg["path.russianroulette.cap"]) == (3, 0.5)   # LuxCore's rule
    cfg = _config("luxcore?engine=bidirvm&bidirvm.alpha=0.9&path.russianroulette.depth=5")
    assert cfg["renderengine.type"] == "BIDIRVMCPU" and cfg["bidirvm.alpha"] == 0.9
    assert cfg["path.russianroulette.depth"] == 5 and cfg["path.pathdepth.total"] == 64


def test_what_luxcore_cannot_build_is_skipped_with_the_reason():
    """Decided before anything renders, so no pyluxcore is needed."""
    def why(spec):
        s = RendererSpec.parse(spec)
        return {n: s.adapter.expressible(A.get(n).scene(12, 12), s) for n in A.names()}
    path = why("luxcore")
    assert "no Phong" in path["phong-furnace"]
    assert "Schlick" in path["ggx-furnace"] and "schlick-furnace" in path["ggx-furnace"]
    assert path["schlick-furnace"] == "" and path["dielectric-furnace"] == "" and path["point-light-sphere"] == ""
    light = why("luxcore?engine=light")
    assert "delta lobe" in light["mirror-furnace"] and "delta lobe" in light["dielectric-furnace"]
    assert light["closed-furnace-0.5"] == ""


def test_the_light_tracer_is_judged_against_the_answer_less_the_emission_seen_directly():
    from harness.suite.applicability import reference_for
    e = A.get("closed-furnace-0.5")
    s = e.scene(12, 12)
    light = RendererSpec.parse("luxcore?engine=light")
    path = RendererSpec.parse("luxcore?engine=bidir")
    assert light.adapter.answer(light) == "indirect" and path.adapter.answer(path) == "all"
    full = reference_for(e, s, None)
    part = reference_for(e, s, None, part=light.adapter.answer(light))
    le = np.asarray(s.objects[0].emitter.radiance)
    # inside an emitting diffuse sphere L = Le / (1 - rho): less Le, the rest rho Le / (1 - rho)
    np.testing.assert_allclose(full.value[full.mask] - part.value[part.mask], np.broadcast_to(le, (part.mask.sum(), 3)))


def test_vertex_merging_and_metropolis_are_judged_by_the_consistency_ladder():
    for text, consistent in (("luxcore?engine=bidirvm", True), ("luxcore?sampler=metropolis", True),
                             ("luxcore?engine=bidir", False), ("luxcore", False)):
        spec = RendererSpec.parse(text)
        cases = build_cases(Settings(command="validate", renderer=spec, scenes=("closed-furnace-0.5",))).cases
        assert (cases[0].checks == ("consistency",)) == consistent, text
        assert bool(spec.adapter.consistent(spec)) == consistent


def test_consistent_is_refused_without_a_renderer(capsys, tmp_path):
    assert main(["suite", "--consistent", "--scenes", "closed-furnace-0.5", "--store", str(tmp_path)]) == 2
    assert "--consistent" in capsys.readouterr().err


def _render(text, scene, spp, seed):
    from harness.renderers import make_renderer
    return make_renderer(text).render(scene, spp, seed)


@needs_luxcore
def test_a_render_halts_with_every_pixel_holding_the_samples_asked_for():
    b = _render("luxcore", A.get("closed-furnace-0.5").scene(12, 12), 16, 3)
    assert b.meta["spp_min"] >= 16 and b.meta["spp_mean"] < 16 * 1.5
    assert b.meta["engine"] == "PATHCPU" and b.meta["luxcore"]


@needs_luxcore
@pytest.mark.parametrize("w,h", [(24, 24), (24, 16), (16, 24)])
def test_the_camera_is_exact_no_pixel_shift_in_either_axis(w, h):
    """The image of the sphere light over the plane against the closed form: the integer shift
    that best aligns them (by correlation over shifts of up to 2 pixels) is none, in both axes and
    every aspect (LuxCore's perspective camera maps film row y to raster H - 1 - y: one row off the
    window it declares, which the adapter corrects; its field of view is along the longer side)."""
    e = A.get("sphere-light-plane")
    s = e.scene(w, h)
    ref = e.reference(s).value[..., 0]
    img = np.mean([np.asarray(_render("luxcore", s, 64, k).mean)[..., 0] for k in range(2)], 0)
    best = max(((dy, dx) for dy in range(-2, 3) for dx in range(-2, 3)),
               key=lambda d: float(np.sum(np.roll(img, d, (0, 1)) * ref)))
    assert best == (0, 0)


@needs_luxcore
def test_a_property_luxcore_refuses_is_one_line(tmp_path, capsys):
    rc = main(["validate", "--renderer", "luxcore?renderengine.type=NOSUCHENGINE", "--scenes", "closed-furnace-0.5",
               "--store", str(tmp_path), "--no-progress"])
    out = capsys.readouterr()
    assert rc != 0 and "Traceback" not in out.err + out.out
    assert "NOSUCHENGINE" in out.err + out.out


def _validate(tmp_path, spec, scenes, *extra):
    out = tmp_path / "v.json"
    rc = main(["validate", "--renderer", spec, "--scenes", *scenes, "--store", str(tmp_path / "s"), "--no-progress",
               "--json", str(out), *extra])
    return rc, {(r["case"].split(" / ")[0], r["name"]): r for r in json.loads(out.read_text())["results"]}


@pytest.mark.slow
@needs_luxcore
def test_luxcore_path_and_light_tracing_pass_and_a_clamp_is_caught(tmp_path):
    # Seed 1, not the default 0: LuxCore is not bit-reproducible for a seed, so a seed fixes only
    # most of its samples, and seed 0's draw of sphere-light-plane holds pixel (8, 9) at z = -4
    # over its main batches. Whether that pixel is tested turns on the pilot's spread, which the
    # threads vary: at seed 0 one run in 7 failed (pixels-max-z, Holm p 0.0083) and four others had
    # worst p 0.047-0.082. Six other seeds show no pixel bias there (pooled chi2 53 over 108
    # pixels, max |z| 2.2; docs/findings/luxcore-clean-settings.md); seed 1 passed 3 runs of 3.
    rc, rows = _validate(tmp_path, "luxcore", ["closed-furnace-0.5", "sphere-light-plane"], "--seed", "1")
    assert rc == 0, {k: (v["status"], v["message"]) for k, v in rows.items() if v["status"] != "PASS"}
    rc, rows = _validate(tmp_path, "luxcore?engine=light", ["closed-furnace-0.5", "sphere-light-plane"], "--seed", "1")
    assert rc == 0, {k: (v["status"], v["message"]) for k, v in rows.items() if v["status"] != "PASS"}
    rc, rows = _validate(tmp_path, "luxcore?clamp=0.5", ["closed-furnace-0.9"], "--seed", "1")
    r = rows[("closed-furnace-0.9", "image-mean")]
    assert rc == 1 and r["status"] == "FAIL" and r["bias"] < -0.05


@pytest.mark.slow
@needs_luxcore
def test_bidirectional_roulette_bias_is_caught_and_gone_without_roulette(tmp_path):
    """docs/findings/luxcore-2-bidir-roulette-mis.md: BIDIRCPU with LuxCore's roulette from depth 3 is
    +7.7% inside the emitting sphere of albedo 0.5; without roulette (depth 30, the closed form
    truncated there differs by 0.5^30) it passes at the 1% target (24 x 8 spp: its variance is
    so small that the profile's floor of samples sets the plan; BIDIRCPU to depth 30 is the
    slowest renderer here, and its reproducibility probe once took three times the run, at 256
    spp before it, where it now renders one of the run's batches again)."""
    rc, rows = _validate(tmp_path, "luxcore?engine=bidir", ["closed-furnace-0.5"])
    r = rows[("closed-furnace-0.5", "image-mean")]
    assert r["status"] == "FAIL" and 0.05 < r["bias"] < 0.1
    rc, rows = _validate(tmp_path, "luxcore?engine=bidir&rr_depth=2000&maxdepth=30", ["closed-furnace-0.5"])
    r = rows[("closed-furnace-0.5", "image-mean")]
    assert r["status"] == "PASS" and r["detectable_at_threshold"] <= 0.01, (r["status"], r["message"])


@pytest.mark.slow
@needs_luxcore
def test_metal2_sampled_by_its_bsdf_is_too_dark(tmp_path):
    """docs/findings/luxcore-1-metal2-sampling-weight.md: PATHCPU on the Schlick-shadowed GGX
    furnace is about -1.3% (the half vector's pdf lacks cos theta_h); our tracer's brdf and
    mis-power pass the same closed form (tests/estimators/test_ggx_shadowing.py)."""
    rc, rows = _validate(tmp_path, "luxcore", ["schlick-furnace"])
    r = rows[("schlick-furnace", "image-mean")]
    assert rc == 1 and r["status"] == "FAIL" and -0.025 < r["bias"] < -0.005, (r["status"], r["bias"])


def test_the_depth_axis_starts_where_luxcore_depth_means_furnace_depth():
    """LuxCore samples the lights at the first vertex whatever the max depth (pathtracer.cpp), so
    its depth 1 renders what furnace's depth 2 is: a depth-1 variation would read as a bias at the
    camera ray (it did, on schlick-furnace). The axis offers 2 and up. BIDIR's depths bound its two
    subpaths, not the path: no truncated closed form applies, so neither depth nor the roulette
    at a depth is offered for it (a diagnosis read "RR off, max_depth 6" as biased there)."""
    from harness.renderers.luxcore import ADAPTER
    vs = ADAPTER.vary("depth", RendererSpec.parse("luxcore"), None)
    assert [v.depth for v in vs] == [2, 3, 4] and all(v.spec.option("maxdepth") == v.depth for v in vs)
    for axis in ("depth", "roulette"):
        why = ADAPTER.vary(axis, RendererSpec.parse("luxcore?engine=bidir"), None)
        assert isinstance(why, str) and "subpaths" in why
