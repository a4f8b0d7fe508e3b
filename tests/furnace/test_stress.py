"""``furnace stress``: listed families, a run that reads back per family, and the cases it
caught in our tracer kept as tests."""
import json

import pytest

import analytic_scenes as A
from estimators import get_variant
from estimators.render import render_sums
from furnace.cli import main


def test_list_names_every_family_with_why(capsys):
    assert main(["stress", "--list"]) == 0
    out = capsys.readouterr().out
    from analytic_scenes.stress import FAMILIES
    for f in FAMILIES:
        assert f in out


def test_a_stress_run_reports_per_family(tmp_path, capsys):
    j = tmp_path / "s.json"
    rc = main(["stress", "--families", "translated", "--store", str(tmp_path / "s"), "--no-progress",
               "--json", str(j)])
    out = capsys.readouterr().out
    assert rc in (0, 3), out
    assert "translated:" in out and "1e+07" in out
    from harness.store import RunStore
    st = RunStore(tmp_path / "s")
    res = st.load_result(st.runs()[0]["run_id"])
    fam = res["stress"][0]
    assert fam["family"] == "translated" and len(fam["members"]) == 4 * 3
    # the tracer's ray epsilon follows the scene's scale: the moved scene gives the same verdicts
    assert all(m["status"] in ("PASS", "INCONCLUSIVE") for m in fam["members"]), fam["members"]
    assert all(m["nonfinite"] == 0 for m in fam["members"])
    assert json.loads(j.read_text())["counts"]["FAIL"] == 0


def test_unknown_family_is_one_line(capsys):
    assert main(["stress", "--families", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown stress family" in err[0]


@pytest.mark.parametrize("kernel", ["auto", "general"])
def test_no_hard_depth_cap_bias_at_albedo_0999(kernel):
    """Found by the closed-furnace-albedo family: the hard depth cap of 4096 vertices stopped
    1.7% of the paths at albedo 0.999 (-1.6% bias) and 66% at 0.9999. Now no path is cut."""
    e = A.get("stress:closed-furnace-albedo@0.999")
    *_, truncated, k = render_sums(e.scene(2, 2), get_variant("brdf-rr-albedo").replace(kernel=kernel), 128, 7)
    assert truncated == 0


def test_mitsuba_export_widens_its_clip_range_to_the_scene_and_only_then():
    """Found by the scaled family: at scale 1e-4 the scene lay inside Mitsuba's default near clip
    (1e-2) and at 1e4 beyond its far clip (1e4); both rendered black."""
    from analytic_scenes.export import mitsuba_tree
    small = mitsuba_tree(A.get("stress:scaled@0.0001").scene(4, 4))["sensor"]
    big = mitsuba_tree(A.get("stress:scaled@10000").scene(4, 4))["sensor"]
    assert small["near_clip"] < 1e-5 and "far_clip" not in small
    assert big["far_clip"] > 1e5 and "near_clip" not in big
    for name in A.names():
        s = mitsuba_tree(A.get(name).scene(4, 4)) \
            if name not in ("phong-furnace", "ggx-correlated-furnace", "schlick-furnace") else {"sensor": {}}
        assert "near_clip" not in s["sensor"] and "far_clip" not in s["sensor"], name   # as before


def test_the_variance_exponent_is_recovered_and_not_invented():
    from harness.stress import _fit_exponent
    r = [1e-1, 1e-2, 1e-3, 1e-4]
    assert _fit_exponent(r, [3.0 * x ** -2 for x in r]) == pytest.approx(-2.0)
    assert _fit_exponent(r, [0.05] * 4) == pytest.approx(0.0, abs=1e-12)
    assert _fit_exponent(r, [0.05, None, 0.0, 0.05]) is None          # fewer than 3 measured values
