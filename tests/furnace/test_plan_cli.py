"""``--plan``: the pilots only, each case's plan printed (batches x spp, what set the spp, the
predicted seconds, samples over the information limit), the same plan the run then uses; and the
plan and the samples-over-limit ratio in a run's JSON."""
import json
import math

import pytest

from furnace.cli import main
from harness.stats.distributions import norm_isf
from harness.store import RunStore

ARGS = ["suite", "--scenes", "closed-furnace-0.5", "sphere-light-plane", "--estimators", "mis-power", "light",
        "--no-progress", "--workers", "1"]
SET_BY = ("image-mean", "pixel skew floor", "profile cap", "profile minimum", "fixed spp")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("plan")
    assert main(ARGS + ["--plan", "--store", str(d / "s"), "--json", str(d / "plan.json")]) == 0
    stored = RunStore(d / "s").runs() if (d / "s" / "index.sqlite").exists() else []
    assert main(ARGS + ["--store", str(d / "s2"), "--json", str(d / "run.json")]) == 0
    return json.loads((d / "plan.json").read_text()), json.loads((d / "run.json").read_text()), stored


def test_the_plan_is_printed_and_stores_nothing(runs, capsys):
    plan, _, stored = runs
    assert plan["format"] == "furnace-plan/1" and stored == []
    assert set(plan["plans"]) == {f"{s} / {e}" for s in ("closed-furnace-0.5", "sphere-light-plane")
                                  for e in ("mis-power", "light")}
    for p in plan["plans"].values():
        assert p["batches"] >= 2 and p["spp"] >= 1 and p["set_by"] in SET_BY
        assert p["predicted_seconds"] > 0


def test_the_plan_is_the_one_the_run_uses(runs):
    plan, run, _ = runs
    for name, p in plan["plans"].items():
        q = run["plans"][name]
        assert (p["batches"], p["spp"], p["set_by"]) == (q["batches"], q["spp"], q["set_by"])
        rendered = {r["batches"] for r in run["results"] if r["case"] == name and r["name"] == "image-mean"}
        assert rendered and max(rendered) >= p["batches"] * 0.25     # (interim looks may stop a case early)
        main_spp = {r["spp"] for r in run["results"] if r["case"] == name and r["name"] == "image-mean"}
        assert main_spp == {p["spp"]}


def test_what_sets_the_spp_is_named(runs):
    from harness.suite.plan import PIXEL_FLOOR_MAX
    plan, run, _ = runs
    # the light over a plane: the image-mean test's need. The closed furnace under MIS: its mean
    # needs little, and near-normal pixel means for the per-pixel tests would need far more than
    # PIXEL_FLOOR_MAX x that: the plan does not grant it, says so, and the run skips those tests
    # with the samples they would need
    assert plan["plans"]["sphere-light-plane / mis-power"]["set_by"] == "image-mean"
    cf = plan["plans"]["closed-furnace-0.5 / mis-power"]
    assert cf["set_by"] == "profile minimum" and cf["pixel_tests_would_need_spp"] > PIXEL_FLOOR_MAX * cf["spp"]
    px = [r for r in run["results"] if r["case"] == "closed-furnace-0.5 / mis-power" and r["name"] == "pixels"]
    assert px and px[0]["status"] == "SKIP" and "needs ~" in px[0]["message"]
    for p in plan["plans"].values():
        if p["set_by"] == "image-mean":    # the plan's own need, above the limit by the t factors
            assert 1.0 < p["planned_over_limit"] < 2.5


def test_samples_over_the_limit_is_recomputable_from_se(runs):
    _, run, _ = runs
    rows = [r for r in run["results"] if r["name"] == "image-mean" and r.get("samples_over_limit")]
    assert len(rows) == 4
    m = sum(1 for r in run["results"] if r["status"] != "SKIP" and r.get("adjusted_p") is not None)
    for r in rows:
        # n* = ((z_{1-a/2} + z_0.99) sigma / target)^2 with sigma = se sqrt(batches x spp), at the
        # row's own threshold: Holm's strictest of its look (at most alpha / m)
        assert 0 < r["threshold"] <= run["alpha"] / m
        sigma = r["se"] * math.sqrt(r["batches"] * r["spp"])
        n_star = ((norm_isf(r["threshold"] / 2) + norm_isf(0.01)) * sigma / run["target_bias"]) ** 2
        assert r["samples_over_limit"] == pytest.approx(r["batches"] * r["spp"] / n_star, rel=1e-9)


@pytest.mark.parametrize("extra, msg", [(["--resume"], "--resume"), (["--junit", "x.xml"], "--junit")])
def test_plan_refuses_what_a_plan_cannot_do(tmp_path, capsys, extra, msg):
    assert main(ARGS + ["--plan", "--store", str(tmp_path / "s")] + extra) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
