"""Blender Cycles behind the adapter protocol (needs an interpreter with bpy: FURNACE_CYCLES_PYTHON)."""
import json
import os

import pytest

from furnace.cli import main
from harness.errors import FurnaceError


def _cycles_or_skip():
    from harness.renderers.cycles import cycles_python
    try:
        return cycles_python()
    except FurnaceError as e:
        pytest.skip(f"no Cycles: {e}")


def test_without_bpy_the_adapter_says_how_to_get_it(monkeypatch):
    import harness.renderers.cycles as C
    monkeypatch.delenv("FURNACE_CYCLES_PYTHON", raising=False)
    monkeypatch.setattr(C.importlib.util, "find_spec", lambda name: None)
    monkeypatch.setattr(C, "DEFAULT_ENV", C.Path("/nonexistent/furnace-cycles"))
    with pytest.raises(FurnaceError, match="Cycles needs an interpreter with bpy: run furnace setup-cycles"):
        C.cycles_python()


@pytest.mark.parametrize("spec, msg", [("cycles?clampp=1", "Cycles has no option 'clampp'"),
                                       ("cycles?denoise=3", "must be true or false"),
                                       ("cycles?shading=phong", "flat or smooth"),
                                       ("cycles?glossy_distribution=phong", "glossy_distribution must be one of"),
                                       ("cycles?sampling_pattern=sobol", "sampling_pattern must be one of"),
                                       ("cycles?segments=7", "segments must be an even number"),
                                       ("mitsuba:path?mesh=7", "mesh must be an even number of segments")])
def test_bad_cycles_options_are_one_line(tmp_path, capsys, spec, msg, monkeypatch):
    monkeypatch.setenv("FURNACE_CYCLES_PYTHON", os.environ.get("FURNACE_CYCLES_PYTHON", "python3"))
    assert main(["validate", "--renderer", spec, "--scenes", "closed-furnace-0.5", "--store", str(tmp_path)]) == 2
    assert msg in capsys.readouterr().err


def _validate(tmp_path, spec, scenes):
    out = tmp_path / "v.json"
    rc = main(["validate", "--renderer", spec, "--scenes", *scenes, "--store", str(tmp_path / "s"), "--no-progress",
               "--json", str(out)])
    return rc, {(r["case"].split(" / ")[0], r["name"]): r for r in json.loads(out.read_text())["results"]}


@pytest.mark.slow
def test_cycles_at_clean_settings_passes_and_a_low_indirect_clamp_fails(tmp_path):
    _cycles_or_skip()
    rc, rows = _validate(tmp_path, "cycles", ["closed-furnace-0.5", "open-furnace-diffuse"])
    assert rc == 0, {k: (v["status"], v["message"]) for k, v in rows.items() if v["status"] != "PASS"}
    rc, rows = _validate(tmp_path, "cycles?clamp_indirect=0.1", ["closed-furnace-0.9"])
    r = rows[("closed-furnace-0.9", "image-mean")]
    assert rc == 1 and r["status"] == "FAIL" and r["bias"] < -0.05


def test_cycles_skips_what_it_cannot_build_with_the_reason():
    """Decided before anything renders, so no bpy is needed."""
    from harness.renderers.spec import RendererSpec
    from harness.suite.applicability import renderer_skip
    import analytic_scenes as A
    spec = RendererSpec.parse("cycles")
    why = {n: renderer_skip(n, A.get(n).scene(), spec) for n in ("phong-furnace", "ggx-furnace",
                                                                 "ggx-correlated-furnace", "point-light-sphere")}
    assert "no Phong BSDF" in why["phong-furnace"]
    assert "height-correlated" in why["ggx-furnace"] and "ggx-correlated-furnace" in why["ggx-furnace"]
    assert why["ggx-correlated-furnace"] == "" and why["point-light-sphere"] == ""


@pytest.mark.slow
def test_cycles_ggx_and_point_light_pass_and_multiscatter_ggx_is_caught(tmp_path):
    """GGX as Cycles defines it (alpha = roughness^2, height-correlated G) and a point light of
    power 4 pi I pass their closed forms; Blender's default Multiscatter GGX adds the energy of
    multiple scattering, a different BSDF, and fails the single-scattering closed form."""
    _cycles_or_skip()
    rc, rows = _validate(tmp_path, "cycles", ["ggx-correlated-furnace", "point-light-sphere"])
    assert rc == 0, {k: (v["status"], v["message"]) for k, v in rows.items() if v["status"] != "PASS"}
    rc, rows = _validate(tmp_path, "cycles?glossy_distribution=MULTI_GGX", ["ggx-correlated-furnace"])
    r = rows[("ggx-correlated-furnace", "image-mean")]
    assert rc == 1 and r["status"] == "FAIL" and r["bias"] > 0.01


def test_setup_cycles_finds_an_environment_that_has_bpy_and_fails_in_one_line(tmp_path, capsys):
    env = tmp_path / "env"
    (env / "bin").mkdir(parents=True)
    fake = env / "bin" / "python"              # answers the version probe as an interpreter with bpy would
    fake.write_text("#!/bin/sh\nprintf 5.0.1\n")
    fake.chmod(0o755)
    assert main(["setup-cycles", "--prefix", str(env)]) == 0
    out = capsys.readouterr().out
    assert "Cycles (bpy 5.0.1) is already in" in out and f"FURNACE_CYCLES_PYTHON={fake}" in out
    assert main(["setup-cycles", "--prefix", str(tmp_path / "new"), "--python", "/nonexistent/python3"]) == 2
    err = capsys.readouterr().err
    assert "creating the environment" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cycles_against_our_tracer_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FURNACE_CYCLES_PYTHON", os.environ.get("FURNACE_CYCLES_PYTHON", "python3"))
    assert main(["validate", "--renderer", "cycles", "--against", "reference", "--scenes", "sphere-light-plane",
                 "--store", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "compare it with --against mitsuba" in err and "Traceback" not in err


@pytest.mark.slow
def test_cycles_against_mitsuba_on_the_same_triangles_passes_and_a_direct_clamp_is_caught(tmp_path):
    """The two-sample check where meshing leaves no exact closed form: Mitsuba is given the PLY
    triangles Cycles renders; clean Cycles agrees with it, a direct-light clamp far below the
    light's contributions does not."""
    _cycles_or_skip()
    pytest.importorskip("mitsuba")
    out = tmp_path / "v.json"

    def welch(spec):
        rc = main(["validate", "--renderer", spec, "--against", "mitsuba", "--scenes", "sphere-light-plane",
                   "--store", str(tmp_path / "s"), "--no-progress", "--json", str(out)])
        rows = [r for r in json.loads(out.read_text())["results"] if r["name"] == "welch-image-mean"]
        assert len(rows) == 1 and "mesh=256" in rows[0]["case"], rows
        return rc, rows[0]
    rc, r = welch("cycles")
    assert r["status"] != "FAIL", r          # (PASS here; INCONCLUSIVE would say what it could not see)
    rc, r = welch("cycles?clamp_direct=0.01")
    assert rc == 1 and r["status"] == "FAIL", r
