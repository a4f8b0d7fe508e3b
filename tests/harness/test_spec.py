"""RendererSpec: parsed once, frozen, the identity of a renderer; cmd: options in the spec."""
import ast
import pickle
from pathlib import Path

import pytest

from harness.errors import FurnaceError
from harness.renderers import make_renderer
from harness.renderers.spec import RendererSpec

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("text,kind,name,label,independent,parallel", [
    ("reference:mis-power?dtype=float32", "reference", "mis-power", "mis-power?dtype=float32", True, True),
    ("reference:", "reference", "mis-power", "", True, True),
    ("mitsuba", "mitsuba", "path", "mitsuba", True, False),
    ("mitsuba:direct?emitter_samples=1", "mitsuba", "direct", "mitsuba:direct?emitter_samples=1", True, False),
    ("cmd:render {scene} -o {output} --q=a?b", "cmd", "render {scene} -o {output} --q=a?b",
     "cmd:render {scene} -o {output} --q=a?b", False, False),
    ("python:toy:good", "python", "toy:good", "python:toy:good", False, True),
])
def test_parse(text, kind, name, label, independent, parallel):
    s = RendererSpec.parse(text)
    assert (s.kind, s.name, s.text, s.label) == (kind, name, text, label)
    assert s.independent_pixels is independent and s.parallel is parallel
    assert pickle.loads(pickle.dumps(s)) == s and hash(s) == hash(RendererSpec.parse(text))


def test_options_are_typed_and_the_config_applies_them():
    s = RendererSpec.parse("reference:light?max_depth=7&dtype=float32&mis_rr=false")
    assert s.option("max_depth") == 7 and s.option("mis_rr") is False and s.option("nope", 3) == 3
    cfg = s.config()
    assert (cfg.max_depth, cfg.dtype, cfg.mis_rr, cfg.emission) == (7, "float32", False, "explicit")
    assert RendererSpec.parse("mitsuba").config() is None


def test_with_options_rewrites_the_text():
    s = RendererSpec.parse("mitsuba:direct?emitter_samples=1").with_options(bsdf_samples=0, variant=None)
    assert s.text == "mitsuba:direct?emitter_samples=1&bsdf_samples=0" and s.option("bsdf_samples") == 0
    with pytest.raises(FurnaceError, match="no key=value options"):
        RendererSpec.parse("cmd:r {output}").with_options(x=1)


@pytest.mark.parametrize("text,kw,msg", [
    ("", {}, "non-empty string"), ("warp:drive", {}, "unknown renderer kind 'warp'"),
    ("mitsuba?variant", {}, "not key=value pairs"), ("cmd:", {}, "needs a command template"),
    ("cmd:render {scene}", {}, "must contain {output}"), ("cmd:render {bogus} {output}", {}, "bad cmd template"),
    ("python:nomodule", {}, "python:<module>:<function>"),
    ("cmd:r {output}", {"scene_format": "obj"}, "scene format must be one of"),
    ("cmd:r {output}", {"timeout": -1.0}, "timeout must be a number of seconds > 0"),
    ("reference:mis-powr", {}, None),
])
def test_bad_specs_are_refused_in_one_line(text, kw, msg):
    if msg is None:                                  # an unknown variant is found when the config is built
        with pytest.raises(FurnaceError, match="unknown estimator 'mis-powr'"):
            RendererSpec.parse(text).config()
        return
    with pytest.raises(FurnaceError, match=msg):
        RendererSpec.parse(text, **kw)


def test_cmd_options_travel_in_the_spec_not_the_environment(monkeypatch):
    monkeypatch.setenv("FURNACE_SCENE_FORMAT", "mitsuba-xml")
    monkeypatch.setenv("FURNACE_CMD_TIMEOUT", "1")
    r = make_renderer(RendererSpec.parse("cmd:r {scene} {output}", scene_format="json", timeout=7.5))
    assert (r.scene_format, r.timeout) == ("json", 7.5)
    # and nothing of ours reads a FURNACE_* variable but four places on this machine, none of which
    # changes a result: the store's home, the interpreter that has bpy (Cycles' own environment;
    # the Blender version that rendered is recorded with every batch), whether the C allocator
    # keeps freed arrays (speed only: renders are bit-identical either way, tests/estimators/test_memory.py)
    # and where albedo tables are kept (speed only: a kept table is the computed one to the bit,
    # tests/analytic_scenes/test_albedo_tables.py)
    reads = []
    for p in ("harness", "estimators", "analytic_scenes", "reports", "furnace"):
        for f in (ROOT / p).rglob("*.py"):
            for node in ast.walk(ast.parse(f.read_text())):
                if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("FURNACE_"):
                    reads.append((f.name, node.value))
    assert sorted(reads) == [("closed_forms.py", "FURNACE_CACHE"), ("cycles.py", "FURNACE_CYCLES_PYTHON"),
                             ("memory.py", "FURNACE_MALLOC"), ("store.py", "FURNACE_HOME")]


def test_declared_independence_and_display_names():
    assert RendererSpec.parse("cmd:/opt/bin/myrender --fast {output}", independent_pixels=True).independent_pixels
    assert RendererSpec.parse("cmd:/opt/bin/myrender --fast {output}").display == "cmd:myrender"
    assert RendererSpec.parse("python:pkg.mod:render_fn").display == "python:render_fn"
    assert RendererSpec.parse("mitsuba", display="Mitsuba path").display == "Mitsuba path"
