"""Other renderers through the protocol: commands, callables, Mitsuba; and
renderers that crash, hang, ignore their seed or write bad images."""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import analytic_scenes as A
from furnace.cli import main
from harness.renderers import RendererError, make_renderer

TOY = Path(__file__).parents[2] / "fixtures" / "toy_renderers.py"
sys.path.insert(0, str(TOY.parent))

from stable_command import toy_command  # noqa: E402


def _cmd(kind):
    """The toy renderer ``kind`` as a command whose template, and so whose batch seeds, are the
    same in every checkout (tests/fixtures/stable_command.py)."""
    return toy_command(kind)


def _validate(tmp_path, renderer, *extra, scenes=("open-furnace-diffuse", "disk-light-plane")):
    tmp_path.mkdir(parents=True, exist_ok=True)
    j = tmp_path / "v.json"
    rc = main(["validate", "--renderer", renderer, "--scenes", *scenes, "--store", str(tmp_path / "s"),
               "--no-progress", "--json", str(j), *extra])
    return rc, (json.loads(j.read_text()) if j.exists() else None)


def test_external_command_good_renderer_passes(tmp_path):
    # (one scene: the biased renderer's test below runs the other, a light over a plane)
    rc, d = _validate(tmp_path, _cmd("good"), "--scene-format", "json", scenes=("open-furnace-diffuse",))
    assert rc == 0, d
    assert any(r["name"] == "pixels" and r["status"] == "SKIP" and "independent pixels" in r["message"]
               for r in d["results"])


def test_external_command_biased_renderer_fails(tmp_path):
    rc, d = _validate(tmp_path, _cmd("biased"), "--scene-format", "json", scenes=("disk-light-plane",))
    assert rc == 1
    bad = [r for r in d["results"] if r["status"] == "FAIL"]
    assert bad and all(r["name"] == "image-mean" for r in bad)
    assert 0.02 < bad[0]["bias"] < 0.04 and bad[0]["ci"][0] > 0


def test_tolerance_is_shown_and_tested(tmp_path):
    rc, d = _validate(tmp_path, _cmd("biased"), "--scene-format", "json", "--tolerance", "0.1",
                      scenes=("open-furnace-diffuse",))
    assert rc == 0
    assert all(r["tolerance"] == 0.1 for r in d["results"] if r["name"] == "image-mean")


def test_renderer_that_ignores_its_seed_is_reported(tmp_path):
    rc, d = _validate(tmp_path, _cmd("same-seed"), "--scene-format", "json", scenes=("open-furnace-diffuse",))
    assert rc == 1
    assert any(r["name"] == "seeds" and r["status"] == "FAIL" and "ignores its seed" in r["message"]
               for r in d["results"])


@pytest.mark.parametrize("kind,msg", [("crash", "exit status 3: toy: fatal error"),
                                      ("noop", "wrote no EXR"),
                                      ("hang", "timed out after 2 s"),
                                      ("shape", "shape (11, 12, 3); expected (12, 12, 3)")])
def test_misbehaving_commands_give_one_line_diagnoses(tmp_path, capsys, kind, msg):
    rc, d = _validate(tmp_path, _cmd(kind), "--scene-format", "json", "--timeout", "2",
                      scenes=("open-furnace-diffuse",))
    assert rc == 1
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err
    fails = [r for r in d["results"] if r["status"] == "FAIL"]
    assert fails and msg in fails[0]["message"], fails


def test_nan_images_fail_the_finite_check(tmp_path):
    rc, d = _validate(tmp_path, _cmd("nan"), "--scene-format", "json", scenes=("open-furnace-diffuse",))
    assert rc == 1
    fin = [r for r in d["results"] if r["name"] == "finite"][0]
    assert fin["status"] == "FAIL" and "NaN or infinite" in fin["message"]


def test_python_callable_adapter(tmp_path):
    rc, _ = _validate(tmp_path, "python:toy_renderers:good")
    assert rc == 0
    rc, d = _validate(tmp_path / "b", "python:toy_renderers:crash", scenes=("mirror-furnace",))
    assert rc == 1 and "RuntimeError: segfault simulated" in json.dumps(d)


@pytest.mark.parametrize("spec,msg", [("cmd:", "needs a command template"), ("cmd:render {scene}", "{output}"),
                                      ("cmd:render {bogus} {output}", "bad cmd template"),
                                      ("python:nomodule_xyz:f", "cannot import"),
                                      ("mitsuba:volpath", "integrator must be one of"),
                                      ("mitsuba?variant=cuda", "variant must be"),
                                      ("mitsuba:direct?max_depth=3", "no option"),
                                      ("reference:mis-powr", "unknown estimator")])
def test_bad_renderer_specs(spec, msg, capsys):
    assert main(["validate", "--renderer", spec, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1


def test_reference_against_itself_passes_two_sample(tmp_path):
    rc, d = _validate(tmp_path, "reference:light", "--against", "reference")
    assert rc == 0
    assert any(r["name"] == "welch-image-mean" and r["status"] == "PASS" for r in d["results"])


@pytest.mark.mitsuba
def test_mitsuba_adapter_protocol():
    pytest.importorskip("mitsuba")
    r = make_renderer("mitsuba")
    s = A.get("sphere-light-plane").scene(8, 8)
    a, b, c = r.render(s, 8, 5), r.render(s, 8, 5), r.render(s, 8, 6)
    assert np.array_equal(a.mean, b.mean) and not np.array_equal(a.mean, c.mean)
    assert a.meta["mitsuba_variant"] in ("llvm_ad_rgb", "scalar_rgb")
    with pytest.raises(RendererError, match="no Phong"):
        r.render(A.get("phong-furnace").scene(4, 4), 4, 0)


@pytest.mark.mitsuba
def test_mitsuba_validate_path_quick(tmp_path):
    pytest.importorskip("mitsuba")
    rc, d = _validate(tmp_path, "mitsuba", scenes=("open-furnace-diffuse", "sphere-light-plane", "ggx-furnace"))
    assert rc == 0, [r for r in d["results"] if r["status"] == "FAIL"]


def test_a_command_sees_a_seed_that_fits_a_32_bit_int(tmp_path):
    # issue 15 item 6: the template's {seed} was the batch's 64-bit seed (the scene file got it
    # modulo 2^31), so a renderer that reads its seed as int32 failed every batch
    # (what is asserted is that every batch rendered and was judged, not the verdict, which is
    # test_external_command_good_renderer_passes's: with the old seed the run ends in a "render"
    # row, "renderer failed: ... out of range for int". Asserting rc == 0 here had failed in a
    # clone at /tmp/s29/ci, whose template's paths drew batches where this correct renderer gave
    # t = 3.15 on 23 dof; the template is now the same in every checkout, stable_command.py)
    rc, d = _validate(tmp_path, _cmd("int32"), "--scene-format", "json", scenes=("open-furnace-diffuse",))
    rows = {r["name"]: r for r in d["results"]}
    assert rc in (0, 1) and "render" not in rows, d
    assert not any("renderer failed" in r["message"] for r in d["results"]), d
    mean = rows["image-mean"]
    assert mean["se"] > 0 and mean["batches"] >= 24 and mean["status"] in ("PASS", "FAIL"), mean
    from harness.renderers.command import command_seed
    assert command_seed(2**63 + 5) == 5 and 0 <= command_seed(-1) < 2**31
