"""--pixel-filter: references as the filter-weighted measurement, and what an undeclared filter looks like."""
import json
from pathlib import Path

import pytest

from furnace.cli import main

FIX = str(Path(__file__).parents[1] / "fixtures")
SCENES = ["sphere-light-plane", "disk-light-plane", "closed-furnace-0.9"]


@pytest.fixture(autouse=True)
def _fixtures_importable(monkeypatch):
    monkeypatch.syspath_prepend(FIX)


def _run(tmp_path, renderer, *extra, scenes=SCENES):
    out = tmp_path / f"v{len(list(tmp_path.glob('v*.json')))}.json"
    rc = main(["validate", "--renderer", renderer, "--scenes", *scenes, "--store", str(tmp_path / "s"),
               "--no-progress", "--json", str(out), *extra])
    rows = json.loads(out.read_text())["results"] if out.exists() else []
    return rc, {(r["case"].split(" / ")[0], r["name"]): r for r in rows}


def test_a_gaussian_renderer_passes_when_declared_and_fails_with_a_hint_when_not(tmp_path):
    rc, rows = _run(tmp_path, "python:toy_renderers:gaussian", "--pixel-filter", "gaussian:0.5")
    assert rc == 0
    assert all(rows[(s, "image-mean")]["status"] == "PASS" for s in SCENES)
    assert "spreads each sample" in rows[("sphere-light-plane", "pixels")]["message"]     # pixels are dependent
    rc, rows = _run(tmp_path, "python:toy_renderers:gaussian")                         # declared: box (default)
    r = rows[("sphere-light-plane", "image-mean")]
    assert rc == 1 and r["status"] == "FAIL" and r["bias"] > 0.1
    assert "next to region boundaries" in r["message"] and "--pixel-filter" in r["message"]
    assert rows[("closed-furnace-0.9", "image-mean")]["status"] == "PASS"            # no boundary, no difference


def test_a_box_renderer_declared_gaussian_fails(tmp_path):
    rc, rows = _run(tmp_path, "python:toy_renderers:good", "--pixel-filter", "gaussian:0.5", scenes=SCENES[:1])
    assert rc == 1 and rows[("sphere-light-plane", "image-mean")]["status"] == "FAIL"


@pytest.mark.parametrize("argv, msg", [
    (["suite", "--renderer", "reference:brdf", "--pixel-filter", "gaussian:0.5"], "measures pixels with a box"),
    (["validate", "--renderer", "mitsuba", "--pixel-filter", "lanczos:2"], "unknown pixel filter 'lanczos'"),
    (["validate", "--renderer", "mitsuba", "--pixel-filter", "gaussian:0.5", "--independent-pixels"],
     "its pixels are not independent"),
    (["validate", "--renderer", "python:toy_renderers:gaussian", "--pixel-filter", "gaussian:0.5", "--against",
      "reference"], "cannot be the second renderer"),
    (["validate", "--renderer", "mitsuba", "--pixel-filter", "blackman-harris:1.5"], "Mitsuba 3 has no"),
])
def test_bad_filter_use_is_one_line_exit_2(tmp_path, capsys, argv, msg):
    assert main(argv + ["--store", str(tmp_path), "--scenes", "sphere-light-plane", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.mitsuba
def test_mitsuba_with_its_default_filter_passes_when_declared_and_fails_when_not(tmp_path):
    pytest.importorskip("mitsuba")
    rc, rows = _run(tmp_path, "mitsuba", "--pixel-filter", "gaussian:0.5", scenes=SCENES[:2])
    assert rc == 0, rows
    rc, rows = _run(tmp_path, "python:toy_renderers:mitsuba_gaussian", scenes=SCENES[:1])
    r = rows[("sphere-light-plane", "image-mean")]
    assert rc == 1 and r["status"] == "FAIL" and "--pixel-filter" in r["message"]


@pytest.mark.mitsuba
@pytest.mark.parametrize("filt", ["mitchell:0.3333333333333333,0.3333333333333333", "tent:1", "gaussian:0.5@open"])
def test_mitsuba_with_other_filters_matches_the_filtered_measurement(tmp_path, filt):
    pytest.importorskip("mitsuba")
    rc, rows = _run(tmp_path, "mitsuba", "--pixel-filter", filt, scenes=SCENES[:1])
    assert rc == 0, {k: (v["status"], v["message"]) for k, v in rows.items()}


@pytest.mark.slow
def test_false_positive_rate_of_the_filtered_measurement_across_seeds(tmp_path):
    """A correct gaussian-filtered renderer declared as such, 16 seeds on three scenes with region
    boundaries: two or more failing runs of 16 would happen with probability < 0.011 at the runs'
    family-wise alpha of 0.01 (measured 2026-12-16: 0 of 20 runs failed)."""
    failing = 0
    for seed in range(16):
        rc, rows = _run(tmp_path, "python:toy_renderers:gaussian", "--pixel-filter", "gaussian:0.5", "--seed",
                        str(seed), scenes=["sphere-light-plane", "disk-light-plane", "open-furnace-diffuse"])
        assert rc in (0, 1, 3)
        failing += any(r["status"] == "FAIL" for r in rows.values())
    assert failing <= 1
