"""furnace validate --scene-file: a user's own scene, judged against a second renderer."""
import json

import pytest

from furnace.cli import main


@pytest.fixture
def scene_file(tmp_path):
    """sphere-light-plane as exported, hand-edited: a red diffuse sphere added on the plane."""
    src = tmp_path / "exported.json"
    assert main(["export", "sphere-light-plane", "--format", "json", "-o", str(src)]) == 0
    d = json.loads(src.read_text())
    d["objects"].append({"shape": {"kind": "sphere", "center": [0.6, 0.3, 0.4], "radius": 0.4, "inward": False},
                         "material": {"kind": "lambertian", "albedo": [0.8, 0.3, 0.2]}, "emitter": None})
    p = tmp_path / "my-scene.json"
    p.write_text(json.dumps(d))
    return p


def _rows(path):
    return json.loads(path.read_text())["results"]


def test_a_scene_file_is_judged_by_the_two_sample_test(tmp_path, scene_file, capsys):
    base = ["validate", "--scene-file", str(scene_file), "--store", str(tmp_path / "s"), "--no-progress"]
    assert main(base + ["--renderer", "reference:brdf", "--json", str(tmp_path / "ok.json")]) == 0
    rows = _rows(tmp_path / "ok.json")
    welch = [r for r in rows if r["name"] == "welch-image-mean"]
    assert len(welch) == 1 and welch[0]["status"] == "PASS" and "user:my-scene" in welch[0]["case"]
    assert not [r for r in rows if r["name"] == "image-mean"]           # no closed form, no closed-form test
    # a planted 3% bias fails it
    assert main(base + ["--renderer", "reference:brdf", "--planted-gain", "1.03", "--json", str(tmp_path / "b.json")]) == 1
    assert [r["status"] for r in _rows(tmp_path / "b.json") if r["name"] == "welch-image-mean"] == ["FAIL"]


def test_an_edited_file_is_a_new_run_not_a_resume(tmp_path, scene_file):
    base = ["suite", "--scene-file", str(scene_file), "--estimators", "light", "--store", str(tmp_path / "s"),
            "--no-progress"]
    assert main(base) == 0
    d = json.loads(scene_file.read_text())
    d["objects"][-1]["material"]["albedo"] = [0.1, 0.1, 0.1]
    scene_file.write_text(json.dumps(d))
    assert main(base + ["--resume"]) == 2              # the stored run's scene is not this one


@pytest.mark.parametrize("edit, msg", [
    (lambda d: d["objects"][0]["material"].update(kind="texture"), "objects[0].material: unknown kind 'texture'"),
    (lambda d: d["objects"][0]["shape"].update(radius=1.0), "objects[0].shape: unknown field(s) ['radius']"),
    (lambda d: d["camera"].update(fov=200), "Camera.fov must be in (0, 180) degrees, got 200"),
    (lambda d: d.pop("format"), "not a furnace scene"),
])
def test_what_the_model_cannot_render_is_named_in_one_line(tmp_path, scene_file, capsys, edit, msg):
    d = json.loads(scene_file.read_text())
    edit(d)
    scene_file.write_text(json.dumps(d))
    rc = main(["validate", "--renderer", "reference:brdf", "--scene-file", str(scene_file), "--store", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_a_missing_or_malformed_file_is_one_line(tmp_path, capsys):
    (tmp_path / "bad.json").write_text("{")
    for f, msg in ((tmp_path / "none.json", "cannot read scene file"), (tmp_path / "bad.json", "malformed")):
        assert main(["validate", "--renderer", "mitsuba", "--scene-file", str(f), "--store", str(tmp_path)]) == 2
        assert msg in capsys.readouterr().err


@pytest.mark.slow
def test_false_positive_rate_of_the_two_sample_path_across_seeds(tmp_path, scene_file):
    """A correct estimator (brdf, light) against our mis-power on a user scene, 16 seeds: each run
    holds its family-wise rate at alpha = 0.01, so two or more failing runs of 16 would happen with
    probability < 0.011 if the rate holds (measured 2026-12-16: 0 of 20, raw Welch p below 0.05 in
    5 of 40)."""
    failing = 0
    for seed in range(16):
        out = tmp_path / f"{seed}.json"
        rc = main(["suite", "--scene-file", str(scene_file), "--estimators", "brdf", "light", "--seed", str(seed),
                   "--store", str(tmp_path / "s"), "--no-progress", "--json", str(out)])
        assert rc in (0, 1, 3)
        failing += any(r["status"] == "FAIL" for r in _rows(out))
    assert failing <= 1
