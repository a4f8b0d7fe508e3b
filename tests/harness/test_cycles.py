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
    with pytest.raises(FurnaceError, match="Cycles needs an interpreter with bpy"):
        C.cycles_python()


@pytest.mark.parametrize("spec, msg", [("cycles?clampp=1", "Cycles has no option 'clampp'"),
                                       ("cycles?denoise=3", "must be true or false"),
                                       ("cycles?shading=phong", "flat or smooth")])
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


@pytest.mark.slow
def test_cycles_skips_what_it_cannot_build_with_the_reason(tmp_path):
    _cycles_or_skip()
    rc, rows = _validate(tmp_path, "cycles", ["point-light-sphere", "phong-furnace"])
    assert rc == 3
    assert "point-light power convention" in rows[("point-light-sphere", "unbiased")]["message"]
    assert "no Phong BSDF" in rows[("phong-furnace", "unbiased")]["message"]
