"""``furnace bench`` end to end: the closed forms it must reproduce, a handicap it must see,
a cost it must measure, and its command line."""
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from furnace.cli import main
from harness.bench import BenchSettings, run_bench
from harness.renderers.spec import RendererSpec

sys.path.insert(0, str(Path(__file__).parents[2] / "fixtures"))


@pytest.fixture(scope="module")
def bench():
    specs = tuple(RendererSpec.parse(s) for s in (
        "reference:uniform", "reference:brdf", "reference:light", "reference:mis-balance", "reference:mis-power",
        "python:bench_renderers:slow_mis_power", "reference:mis-power?gain=1.05"))
    return run_bench(BenchSettings(scenes=("open-furnace-diffuse",), specs=specs, budget=8, rounds=8, size=16,
                                   mitsuba=False, workers=1, spp=512))    # one process: the python: twin renders in-process


def _by(res, name):
    return next(r for r in res["scenes"][0]["contestants"] if r["renderer"] == name)


def test_measured_variances_agree_with_the_closed_forms(bench):
    th = {t["claim"]: t["result"] for t in bench["theory"] if "closed form" in t["claim"]}
    for v in ("uniform", "brdf", "light", "mis-balance", "mis-power"):
        claim = next(c for c in th if c.startswith(f"{v}: "))
        assert th[claim] == "agrees", (claim, th)
    assert _by(bench, "reference:brdf")["variance"]["exact"]
    # the planted gain scales the variance by 1.05^2: the check sees it
    assert th["mis-power?gain=1.05: per-sample variance = closed form 0.02425"] == "contradicts", th


def test_ranking_follows_the_closed_form_variances_and_sees_a_slower_twin(bench):
    rk = bench["scenes"][0]["ranking"]
    order = rk["order"]
    assert order[0] == "brdf"                                     # exact
    # closed form: mis-power 0.026 < mis-balance 0.049 < uniform 0.13 < light 0.67 (equal cost): the
    # order always; significance where the ratio is large enough to survive a busy machine's timing
    # noise with 8 rounds (the test's power on a quiet one is in test_analysis's synthetic runs)
    for a, b, big in (("mis-power", "mis-balance", False), ("mis-balance", "uniform", False),
                      ("uniform", "light", True), ("mis-power", "uniform", True)):
        pr = next(p for p in rk["pairs"] if {p["better"], p["worse"]} == {a, b})
        assert pr["better"] == a and (pr["significant"] or not big), pr
    # the same estimator idling 3x as long: significantly less efficient. (How close the measured
    # ratio comes to 4 is timing, which a loaded machine moves: a run under the default tests'
    # two workers measured 6.2, CI 4.3-8.8; benchmarks/twin_ratio.py measures it, not CI.)
    pr = next(p for p in rk["pairs"] if {p["better"], p["worse"]} == {"mis-power", "python:slow_mis_power"})
    assert pr["better"] == "mis-power" and pr["significant"] and pr["ratio"] > 2.5, pr
    slow = _by(bench, "python:bench_renderers:slow_mis_power")
    assert slow["variance"]["source"] == "moments"                # it returned our Batch with moments


def test_a_planted_bias_is_a_floor_that_no_budget_gets_below(bench):
    g = _by(bench, "reference:mis-power?gain=1.05")
    assert g["bias"]["significant"] and g["bias"]["value"] == pytest.approx(0.05, abs=0.01)
    assert g["time_to_error"]["0.01"]["how"] == "never: error floor"
    ok = _by(bench, "reference:mis-power")
    assert not ok["bias"]["significant"]
    assert ok["time_to_error"]["0.01"]["seconds"] > 0
    # the suite's image-mean test, its spread pooled over our tracer's independent pixels
    assert g["bias"]["test"] == ok["bias"]["test"] == "image mean, pooled over independent pixels"
    tv = ok["time_to_verdict"]
    assert tv["0.001"]["seconds"] > tv["0.01"]["seconds"] > 0     # 10x smaller bias: ~100x the samples


def test_the_result_is_strict_json_with_machine_and_seeds(bench, tmp_path):
    from reports.bench import write_bench_json
    p = tmp_path / "b.json"
    write_bench_json(bench, p)
    d = json.loads(p.read_text())
    assert d["machine"]["cores"] >= 1 and d["machine"]["versions"]["numpy"]
    assert d["settings"]["seed"] == 0 and d["format"] == "furnace-bench/1"
    assert d["scenes"][0]["contestants"][1]["efficiency"]["value"] is None     # brdf: exact, inf -> null


def test_the_cost_fit_recovers_a_known_cost():
    """The fit of seconds = overhead + spp x per_spp over a ladder finds both (here from exact
    seconds, so that no machine's load can fail it; a sleeping renderer timed for real is
    benchmarks/cost_fit_sleepy.py, whose noise is a benchmark's, not a test's)."""
    from harness.bench.analysis import _fit_cost
    spp = [4, 16, 64, 256]
    overhead, per = _fit_cost(spp, np.array([0.020 + 2e-4 * n for n in spp]))
    assert overhead == pytest.approx(0.020, rel=1e-9) and per == pytest.approx(2e-4, rel=1e-9)
    # times that fall with spp (a noisy machine): never a negative cost, the fit through the origin
    overhead, per = _fit_cost(spp, np.array([0.6, 0.5, 0.5, 0.4]))
    assert overhead == 0.0 and per == pytest.approx((0.6 * 4 + 0.5 * 16 + 0.5 * 64 + 0.4 * 256) / (16 + 256 + 4096 + 65536))


def test_command_line_errors_are_one_line(capsys, tmp_path):
    from harness.store import RunStore
    RunStore(tmp_path / "s")                       # an empty store (a store that does not exist: below)
    for argv, msg in ((["bench", "--scenes", "no-such-scene"], "no-such-scene"),
                      (["bench", "--budget", "0"], "budget must be a number > 0"),
                      (["bench", "--rounds", "2"], "rounds must be an integer >= 3"),
                      (["bench", "--renderer", "nope:x"], "unknown renderer kind"),
                      (["report", "-o", str(tmp_path / "r"), "--store", str(tmp_path / "s")], "no stored run"),
                      (["report", "nosuchrun", "-o", str(tmp_path / "r"), "--store", str(tmp_path / "s")],
                       "no such run"),
                      (["report", "-o", str(tmp_path / "r"), "--store", str(tmp_path / "typo")], "no run store")):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and msg in err[0], (argv, err)


def test_a_crashing_contestant_is_reported_and_the_others_finish(tmp_path, capsys):
    rc = main(["bench", "--scenes", "mirror-furnace", "--renderer", "python:toy_renderers:crash",
               "--renderer", "reference:brdf", "--budget", "1", "--rounds", "3", "--size", "8",
               "--store", str(tmp_path), "--no-progress", "--json", str(tmp_path / "b.json")])
    out = capsys.readouterr().out
    assert rc == 1
    d = json.loads((tmp_path / "b.json").read_text())
    rows = {r["renderer"]: r for r in d["scenes"][0]["contestants"]}
    assert "segfault simulated" in rows["python:toy_renderers:crash"]["error"]
    assert rows["reference:brdf"]["variance"]["exact"]
    assert "failed" in out and math.isfinite(d["seconds"])


def test_an_error_that_does_not_fall_with_n_is_an_rmse_floor_even_without_a_mean_bias():
    specs = (RendererSpec.parse("reference:mis-power"), RendererSpec.parse("python:bench_renderers:checker_bias"))
    res = run_bench(BenchSettings(scenes=("closed-furnace-0.5",), specs=specs, budget=2, rounds=6, size=16,
                                  spp=1024, mitsuba=False, workers=1))
    ok, bad = res["scenes"][0]["contestants"]
    assert not ok["floor"]["significant"] and not ok["bias"]["significant"]
    assert bad["floor"]["significant"] and bad["floor"]["value"] == pytest.approx(0.02, rel=0.25)
    assert bad["floor"]["from"] == ok["floor"]["from"] == "the top rung's squared error less its moments' variance"
    assert not bad["bias"]["significant"]                      # the checkerboard averages out
    assert bad["time_to_error"]["0.01"]["how"] == "never: error floor"


def test_a_biased_contestant_is_marked_in_the_ranking(tmp_path, capsys):
    """The cheapest per unit error at the wrong answer is no winner: a contestant with a significant
    mean bias is named as biased beside the scene's ranking."""
    rc = main(["bench", "--scenes", "open-furnace-diffuse", "--renderer", "python:toy_renderers:biased",
               "--renderer", "reference:mis-power", "--budget", "2", "--rounds", "7", "--size", "8",
               "--store", str(tmp_path), "--no-progress", "--json", str(tmp_path / "b.json")])
    out = capsys.readouterr().out
    d = json.loads((tmp_path / "b.json").read_text())
    rows = {r["renderer"]: r for r in d["scenes"][0]["contestants"]}
    assert rows["python:toy_renderers:biased"]["bias"]["significant"]
    assert rows["python:toy_renderers:biased"]["floor"]["from"] == "the top two rungs' fit"     # images only
    assert not rows["reference:mis-power"]["bias"]["significant"]
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("open-furnace-diffuse:"))
    import re
    assert re.search(r"biased, so not comparable: python:biased \+(2\.9|3\.0)\d*%", line), line     # (+3% planted)
    assert "mis-power" not in line.split("[")[1], line
    assert rc in (0, 1, 3)
    from reports.html import _winners
    page = _winners(d)      # the report's answer to "which is cheapest per unit error?"
    assert "<b>mis-power</b>" in page and re.search(r"biased, so not comparable: python:biased \+(2\.9|3\.0)", page)


def test_rounds_with_zero_variance_give_an_unbounded_interval_not_a_traceback(capsys):
    """A dielectric furnace at 16 spp: most rounds see no variance at all, a few a rare path
    (a heavy tail). The log efficiency then spans hundreds of nats; its interval's top is
    unbounded, printed as inf (it raised OverflowError, then a ValueError in the console)."""
    from reports.bench import print_bench
    res = run_bench(BenchSettings(scenes=("dielectric-furnace",), specs=(RendererSpec.parse("reference:brdf"),),
                                  rounds=8, size=16, spp=16, mitsuba=False, workers=1))
    r = res["scenes"][0]["contestants"][0]
    assert 0.0 in r["variance_rounds"] and max(r["variance_rounds"]) > 0 and not r["variance"]["exact"]
    assert r["efficiency"]["ci"][1] == math.inf
    print_bench(res)
    assert ", inf]" in capsys.readouterr().out


def test_the_ladder_reaches_the_error_it_times_where_a_render_there_is_cheap():
    from harness.bench.measure import MEASURE_MARGIN, MIN_TOP, top_for_error
    # v = 1: 1% needs 10^4 spp; with the margin, 2 x 10^4, which at 1 us a spp is 0.02 s a render
    assert top_for_error(1.0, 1e-6, cap=1.0) == int(MEASURE_MARGIN * 1e4)
    assert top_for_error(1.0, 1e-3, cap=1.0) is None             # 20 s a render: over the cap
    assert top_for_error(1e-6, 1e-6, cap=1.0) == MIN_TOP          # (never below the budget's floor)
    assert top_for_error(0.0, 1e-6, cap=1.0) is None and top_for_error(1.0, 1e-6, cap=0.0) is None
    # end to end: an open furnace's uniform sampling reaches 1% within the cap, so its time is measured
    # (a cap of 60 s a render, where 2 x 10^4 spp at 8 x 8 takes well under 1 s: the cap reads the time per
    # spp from two small pilots, whose difference a loaded machine can inflate many times; at a 1 s cap
    # this machine shared with two other jobs, on 2026-12-24, sized the ladder by the budget instead; and
    # a budget of 0.01 s, whose own top is the floor MIN_TOP at any speed: at 1 s a pilot of 0.5 ms or less
    # (16 spp at 8 x 8) gives the budget a top of 4096 spp, above the error's 2414, and the label "by the
    # budget"; the default tests failed so on 2026-12-24 evening, the machine shared with five other jobs)
    res = run_bench(BenchSettings(scenes=("open-furnace-diffuse",), specs=(RendererSpec.parse("reference:brdf"),
                                                                           RendererSpec.parse("reference:uniform")),
                                  budget=0.01, rounds=3, size=8, mitsuba=False, workers=1, measure_cap=60.0))
    brdf, uniform = res["scenes"][0]["contestants"]
    assert uniform["ladder_sized"] == "to its 1% error" and uniform["rungs"][-1]["rrmse"] < 0.01
    assert uniform["time_to_error"]["0.01"]["how"] == "interpolated"
    assert brdf["time_to_error"]["0.01"]["how"] == "exact: any sample count"     # (albedo-ideal sampling)
    # without the cap the budget sizes the ladder; a budget this small puts its top at the floor MIN_TOP
    # on any machine (at 1 s the top was 1024 spp here, 1.2%, and one rung higher on a quieter machine,
    # where it crossed 1% and was interpolated: a clean-clone .ci/run failed so on 2026-12-24)
    off = run_bench(BenchSettings(scenes=("open-furnace-diffuse",), specs=(RendererSpec.parse("reference:uniform"),),
                                  budget=0.01, rounds=3, size=8, mitsuba=False, workers=1, measure_cap=0.0))
    r = off["scenes"][0]["contestants"][0]
    assert r["ladder_sized"] == "by the budget" and r["rungs"][-1]["spp"] == MIN_TOP
    assert r["rungs"][-1]["rrmse"] > 0.01 and "extrapolated" in r["time_to_error"]["0.01"]["how"]
