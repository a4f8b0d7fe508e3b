"""furnace diagnose: each planted defect is traced to its component, and to no other."""
import json
from pathlib import Path

import numpy as np
import pytest

from furnace.cli import main

FIX = str(Path(__file__).parents[1] / "fixtures")


@pytest.fixture(autouse=True)
def _fixtures_importable(monkeypatch):
    monkeypatch.syspath_prepend(FIX)


def _diagnose(tmp_path, renderer, scene, *extra):
    out = tmp_path / f"d{len(list(tmp_path.glob('d*.json')))}.json"
    rc = main(["diagnose", "--renderer", renderer, "--scene", scene, "--store", str(tmp_path / "s"), "--no-progress",
               "--json", str(out), *extra])
    assert rc == 0
    return json.loads(out.read_text())["diagnosis"]


# (renderer, scene, the components the diagnosis must name, a phrase of its conclusion). The MIS
# weights that leave out the light-selection probability are wrong in two places the axes see: the
# MIS weights (each technique alone is right) and the light selection (one light picked at random)
PLANTED = [
    ("reference:broken:light-pdf-x2", "disk-light-plane", {"light-sampling"}, "light sampling"),
    ("reference:broken:mis-ignores-pick", "rect-lights-plane", {"light-selection", "mis-weights"},
     "one light is picked at random"),
    ("reference:broken:no-rr-division", "closed-furnace-0.5", {"russian-roulette"}, "with Russian roulette and right"),
    ("python:planted:one_quadrant", "closed-furnace-0.5", {"region:top-left quadrant"}, "top-left quadrant"),
    ("python:planted:from_depth_3", "closed-furnace-0.5", {"depth>=3"}, "from vertex 3 on"),
    ("python:planted:several_lights", "rect-lights-plane", {"light-selection", "mis-weights"},
     "one light is picked at random"),
]
# components that are not a place in the renderer but a description of where the bias shows
DESCRIPTIVE = {"shared", "1/N"}


def _truly_concentrated(renderer, scene_name, spp=1 << 16, renders=4) -> set:
    """The regions where the renderer's bias truly concentrates by the diagnosis's own standard
    (``diagnose._region_clue``: the rest's bias below a third of the region's), from its renders of
    ``renders`` x ``spp`` samples a pixel against the closed form (a quadrant's relative bias to
    ~0.1%), at the quick profile's 12 x 12. The MIS weights without the pick probability bias
    rect-lights-plane by -12% on its right half and -2% on its left (the lights' layout), so
    a diagnosis may say so, and must not name a region where the bias is not so confined."""
    import analytic_scenes as A
    from harness.diagnose import _complement, _regions
    from harness.renderers import make_renderer
    entry = A.get(scene_name)
    s = entry.scene(12, 12)
    ref = entry.reference(s)
    r = make_renderer(renderer)
    img = sum(np.asarray(r.render(s, spp, 1000 + k).mean) for k in range(renders)) / renders
    live = ref.mask & ~np.all(img == ref.value, axis=2)
    bias = {}
    for name, sel in _regions(s, live):
        m = sel & live
        if m.sum() >= 4 and ref.value[m].sum() > 0:
            bias[name] = float(img[m].sum() / ref.value[m].sum() - 1)
    return {f"region:{n}" for n, b in bias.items()
            if _complement(n) in bias and abs(bias[_complement(n)]) < abs(b) / 3}


@pytest.mark.parametrize("renderer, scene, components, phrase", PLANTED, ids=[p[0].split(":")[-1] for p in PLANTED])
def test_a_planted_defect_is_named_and_nothing_else(tmp_path, renderer, scene, components, phrase):
    d = _diagnose(tmp_path, renderer, scene)
    depth = any(c.startswith("depth") for c in components)
    named = [c for c in d["components"] if c not in DESCRIPTIVE and not c.startswith("depth>=")] \
        + [c for c in d["components"] if c.startswith("depth>=") and depth]
    # beyond the planted components, only a region where the bias truly concentrates (read from
    # the renderer itself at 2^18 samples a pixel, only when the diagnosis names one)
    extra = set(named) - components
    allowed = _truly_concentrated(renderer, scene) if extra else set()
    assert components <= set(d["components"]) and extra <= allowed, (d["components"], d["conclusion"], allowed)
    assert phrase in d["conclusion"]
    assert d["base"]["status"] == "FAIL"


def test_a_correct_renderer_has_nothing_to_localise(tmp_path):
    # declared with independent pixels, as our tracer's are: its per-pixel tests run too, and the
    # image-mean test pools its spread over the pixels (the planted ones above take the image
    # means alone; at the same target this run took 30-41 s of the default run that way, 18 s so)
    d = _diagnose(tmp_path, "python:planted:correct", "rect-lights-plane", "--independent-pixels")
    assert d["components"] == [] and "nothing to localise" in d["conclusion"]
    assert not [s for s in d["steps"] if s["status"] == "biased"]


def test_axes_that_do_not_apply_say_why_and_each_axis_has_its_command(tmp_path):
    d = _diagnose(tmp_path, "python:toy_renderers:good", "closed-furnace-0.5", "--axes", "depth", "technique",
                  "sample-count")
    assert "cannot set its path depth (a {max_depth} field)" in d["skipped_axes"]["depth"]
    assert "sample-count" in d["reproduce"] and "--axes sample-count" in d["reproduce"]["sample-count"]
    assert [s["spp"] for s in d["steps"]] == [4, 32, 256]


def test_validate_names_the_diagnose_command_for_a_failing_case(tmp_path, capsys):
    rc = main(["suite", "--estimators", "broken:light-pdf-x2", "--scenes", "disk-light-plane", "--store", str(tmp_path),
               "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 1
    assert "next: furnace diagnose --renderer reference:broken:light-pdf-x2 --scene disk-light-plane" in out


@pytest.mark.parametrize("argv, msg", [
    (["--renderer", "mitsuba", "--scene", "no-such"], "unknown scene"),
    (["--renderer", "reference:brdf", "--scene", "closed-furnace-0.5", "--axes", "colour"], "unknown axis 'colour'"),
])
def test_bad_diagnose_arguments_are_one_line(tmp_path, capsys, argv, msg):
    assert main(["diagnose", *argv, "--store", str(tmp_path)]) == 2
    assert msg in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.mitsuba
def test_mitsubas_closed_furnace_bias_is_traced_to_its_mis_weights(tmp_path):
    """The README's Mitsuba finding 1, localised by hand at the time (the bias survives max_depth 2,
    each technique alone is exact, only their MIS combination is biased), found without a human."""
    pytest.importorskip("mitsuba")
    d = _diagnose(tmp_path, "mitsuba", "closed-furnace-0.5", "--target-bias", "0.001")
    assert "mis-weights" in d["components"] and "depth>=2" in d["components"], d["conclusion"]
    assert not {"light-sampling", "bsdf-sampling", "shared", "russian-roulette"} & set(d["components"])
    tech = {s["value"]: s["status"] for s in d["steps"] if s["axis"] == "technique"}
    assert tech == {"bsdf": "unbiased", "light": "unbiased", "mis": "biased"}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["no-rr-division", "no-cos", "light-pdf-x2", "mis-ignores-pick", "cosine-as-uniform",
                                  "no-env-weight"])
def test_every_broken_variant_is_diagnosed_to_its_component(tmp_path, name):
    """The README's table: each broken variant on each of its target scenes."""
    from estimators.variants import BROKEN
    expect = {"no-rr-division": {"russian-roulette"}, "no-cos": {"shared"}, "light-pdf-x2": {"light-sampling"},
              "mis-ignores-pick": {"light-selection", "mis-weights"}, "cosine-as-uniform": {"bsdf-sampling"},
              "no-env-weight": {"light-sampling"}}[name]
    for scene in BROKEN[name].targets:
        d = _diagnose(tmp_path, f"reference:broken:{name}", scene)
        named = {c for c in d["components"] if not c.startswith("depth>=") and c not in DESCRIPTIVE - {"shared"}}
        assert named == expect, (scene, d["components"], d["conclusion"])


@pytest.mark.slow
def test_a_command_renderer_takes_the_diagnosis_fields_from_its_template(tmp_path):
    """A cmd: renderer whose template has {max_depth}: the depth axis runs through it and finds a
    defect planted from vertex 3 on; the axes it does not offer say which field they need."""
    import sys
    sys.path.insert(0, FIX)
    from stable_command import fixture_command      # (the same template, and batches, in every checkout)
    tpl = fixture_command("planted", "from_depth_3 {scene} {spp} {seed} {output} {max_depth} {technique} {light_pick} "
                          "{roulette}")
    d = _diagnose(tmp_path, tpl, "closed-furnace-0.5", "--scene-format", "json", "--axes", "depth")
    assert "depth>=3" in d["components"], d["conclusion"]
    assert [s["status"] for s in d["steps"]][:2] == ["unbiased", "unbiased"]


def test_a_renderer_that_ignores_its_seed_is_named_so(tmp_path):
    d = _diagnose(tmp_path, "python:toy_renderers:same_seed", "closed-furnace-0.5", "--axes", "sample-count")
    assert "seed" in d["components"] and "same image for different seeds" in d["conclusion"]


def test_cycles_light_tree_is_a_light_selection_variation_and_its_pattern_is_named():
    """Planned without rendering (no bpy needed): Cycles' light tree on and off on a scene of one
    emitting object (many triangles to Cycles); the pattern 'biased with the tree, shown free of that
    bias without it' names the tree, and a tree-off step within noise of the biased one names nothing."""
    from harness.diagnose import conclude, plan_diagnosis
    from harness.renderers.spec import RendererSpec
    _, steps, skipped = plan_diagnosis(RendererSpec.parse("cycles"), "closed-furnace-0.99", 12, ("light-selection",))
    assert "light-selection" not in skipped
    assert [(s.value, s.case.spec.option("light_tree")) for s in steps] == [("tree", True), ("power", False)]

    def d(power_bias):
        rows = [{"axis": "light-selection", "value": "tree", "status": "biased", "bias": 0.0095, "se": 0.0012},
                {"axis": "light-selection", "value": "power", "status": "unbiased", "bias": power_bias, "se": 0.0007}]
        return {"base": {"status": "FAIL", "bias": 0.0095}, "steps": rows, "regions": [], "tests": 2}
    text, comps = conclude(d(0.001))
    assert comps == ["light-tree"] and "Cycles' light tree" in text
    text, comps = conclude(d(0.007))          # 'unbiased' but not shown different from the biased step
    assert "light-tree" not in comps


def test_cycles_sample_pattern_is_an_axis_and_a_biased_pattern_is_named():
    from harness.diagnose import conclude, plan_diagnosis
    from harness.renderers.spec import RendererSpec
    _, steps, skipped = plan_diagnosis(RendererSpec.parse("cycles"), "closed-furnace-0.99", 12, ("sampler",))
    assert [s.case.spec.option("sampling_pattern") for s in steps] == ["TABULATED_SOBOL", "BLUE_NOISE"]
    _, _, skipped = plan_diagnosis(RendererSpec.parse("reference:mis-power"), "closed-furnace-0.5", 12, ("sampler",))
    assert "independent uniforms" in skipped["sampler"]
    rows = [{"axis": "sampler", "value": "TABULATED_SOBOL", "status": "biased", "bias": 0.0095, "se": 0.0012},
            {"axis": "sampler", "value": "BLUE_NOISE", "status": "unbiased", "bias": -0.0005, "se": 0.0010}]
    text, comps = conclude({"base": {"status": "FAIL", "bias": 0.0095}, "steps": rows, "regions": [], "tests": 2})
    assert comps == ["sampler"] and "sample pattern tabulated_sobol" in text
