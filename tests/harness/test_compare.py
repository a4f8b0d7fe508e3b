"""furnace compare: each measure's test on synthetic case statistics whose truth is known (right
when the same, worse or better when planted so), its false-"worse" rate over many draws with
skewed batch means, and the command line: baselines, --baseline, Markdown, JUnit, bad input."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from furnace.cli import main
from harness.compare import baseline, compare, load_stats
from harness.errors import FurnaceError


def _stats(rng, *, bias=0.0, var=1.0, sec=1.0, B=32, spp=256, pixels=144, moments=True, scene="s", skew=0.0):
    """One side's statistics: B batch errors of per-sample relative sd sqrt(var) / sqrt(spp * pixels)
    (skewed by ``skew``: a lognormal factor), a per-sample variance estimated from B per-batch
    estimates (relative sd 2% each), and per-batch seconds around ``sec`` (5% noise)."""
    se_batch = math.sqrt(var / (spp * pixels))
    if skew:
        z = rng.lognormal(0, skew, B)
        z = (z - math.exp(skew ** 2 / 2)) / math.sqrt((math.exp(skew ** 2) - 1) * math.exp(skew ** 2))
    else:
        z = rng.normal(0, 1, B)
    errors = bias + se_batch * z
    per = var * (1 + 0.02 * rng.normal(0, 1, B))
    seconds = sec * spp * pixels * 1e-7 * np.exp(0.05 * rng.normal(0, 1, B))
    return {"scene": scene, "renderer": "x", "size": 12, "spp": spp, "batches": B, "pixels": pixels,
            "errors": errors.tolist(), "variance": float(per.mean()), "variance_se": float(per.std(ddof=1) / math.sqrt(B)),
            "variance_source": "moments" if moments else "batch means (jackknife)", "seconds": seconds.tolist(),
            "status": "PASS"}


def _one(base, new, **kw):
    c = compare({"c": base}, {"c": new}, **kw)
    return c.cases[0], {m.name: m for m in c.cases[0].measures}


def test_the_same_renderer_compares_as_same():
    rng = np.random.default_rng(1)
    case, m = _one(_stats(rng, B=64, spp=2048), _stats(rng, B=64, spp=2048), time="paired")
    assert case.word == "same", [(x.name, x.word, x.reason) for x in case.measures]
    assert m["variance"].ci[0] < 1 < m["variance"].ci[1]


def test_a_planted_bias_is_worse_in_bias_only():
    rng = np.random.default_rng(2)
    case, m = _one(_stats(rng, B=64, spp=2048), _stats(rng, B=64, spp=2048, bias=0.01), time="paired")
    assert m["bias"].word == "worse" and m["variance"].word == "same" and case.word == "worse"


def test_a_bias_that_went_away_is_better():
    rng = np.random.default_rng(3)
    _, m = _one(_stats(rng, B=64, spp=2048, bias=0.02), _stats(rng, B=64, spp=2048), time="paired")
    assert m["bias"].word == "better"


def test_ten_percent_more_variance_is_worse_in_variance_not_in_bias():
    rng = np.random.default_rng(4)
    case, m = _one(_stats(rng, B=64, spp=2048), _stats(rng, B=64, spp=2048, var=1.1), time="paired")
    assert m["variance"].word == "worse" and m["bias"].word in ("same", "inconclusive")
    assert m["variance"].ci[0] > 1.05


def test_a_slower_renderer_is_worse_in_time_only_when_time_is_compared():
    rng = np.random.default_rng(5)
    b, n = _stats(rng, B=64, spp=2048), _stats(rng, B=64, spp=2048, sec=1.2)
    _, m = _one(b, n, time="paired")
    assert m["time"].word == "worse" and m["variance"].word == "same"
    _, m = _one(b, n, time="not compared", time_note="another machine")
    assert not m["time"].judged and m["time"].word == "same"
    assert "another machine" in m["time"].reason


def test_too_few_samples_is_inconclusive_and_says_what_it_needs():
    rng = np.random.default_rng(6)
    _, m = _one(_stats(rng, B=8, spp=16, var=4.0), _stats(rng, B=8, spp=16, var=4.0))
    assert m["bias"].word == "inconclusive" and "samples" in m["bias"].reason


def test_cases_in_only_one_run_are_listed_and_a_newly_failing_case_is_worse():
    rng = np.random.default_rng(7)
    a, b = _stats(rng), _stats(rng)
    c = compare({"both": a, "gone": _stats(rng)}, {"both": {**b, "status": "FAIL"}, "added": _stats(rng)})
    words = {x.case: x.word for x in c.cases}
    assert words == {"both": "worse", "gone": "only in base", "added": "only in new"}
    assert c.exit_code == 1
    assert "newly failing" in next(x for x in c.cases if x.case == "both").note


def test_holm_covers_the_whole_comparison():
    """Twenty cases with the same truth: their measures are one family, so a p-value that one case
    alone would have rejected at alpha is not rejected with the others."""
    rng = np.random.default_rng(8)
    base = {f"c{i}": _stats(rng, B=64, spp=2048) for i in range(20)}
    new = {f"c{i}": _stats(rng, B=64, spp=2048) for i in range(20)}
    c = compare(base, new, time="paired")
    adjusted = [m.adjusted_p for x in c.cases for m in x.measures if m.judged]
    raw = [m.p_value for x in c.cases for m in x.measures if m.judged]
    assert len(adjusted) == 60 and min(adjusted) >= min(raw) * 1.0
    assert all(a >= p for a, p in zip(adjusted, raw))


@pytest.mark.slow        # (2 x 1000 comparisons: about 30 s; a rate over many draws, run in CI's slow step)
@pytest.mark.parametrize("moments", [True, False])
def test_the_false_worse_rate_is_at_most_alpha_with_skewed_batch_means(moments):
    """1000 comparisons of one renderer with itself, batch means lognormal-skewed (sigma 0.5), at
    alpha 0.05: the false-"worse" rate stays within alpha (binomial 99.9% bound: 72 of 1000)."""
    rng = np.random.default_rng(9 if moments else 10)
    worse = 0
    for _ in range(1000):
        c = compare({"c": _stats(rng, B=32, skew=0.5, moments=moments)},
                    {"c": _stats(rng, B=32, skew=0.5, moments=moments)}, alpha=0.05, time="paired")
        worse += c.cases[0].word == "worse"
    assert worse <= 72, worse


def test_bad_tolerances_are_refused():
    with pytest.raises(FurnaceError, match="variance tolerance"):
        compare({}, {}, variance_tolerance=-1)
    with pytest.raises(FurnaceError, match="alpha"):
        compare({}, {}, alpha=2)


def test_a_baseline_is_statistics_only_and_diffs_well():
    rng = np.random.default_rng(11)
    res = {"format": "furnace-verdict/1", "run_id": "r", "settings": {"seed": 0}, "machine": {"cpu": "x"},
           "case_stats": {"b": _stats(rng), "a": _stats(rng)}, "images": {"a": "/x.exr"}, "results": []}
    b = baseline(res)
    assert list(b["cases"]) == ["a", "b"] and "images" not in b and "results" not in b
    text = json.dumps(b, indent=1, sort_keys=True)
    assert len(text) < 4000 * len(b["cases"])
    assert load_stats(b)[0] == b["cases"]
    with pytest.raises(FurnaceError, match="no case statistics"):
        baseline({"format": "furnace-verdict/1", "results": []})


def _validate(tmp_path, *extra, seed=0, renderer="reference:mis-power", scenes=("closed-furnace-0.5",)):
    return main(["validate", "--renderer", renderer, "--scenes", *scenes, "--store", str(tmp_path / "store"),
                 "--no-progress", "--seed", str(seed), *extra])


def test_baseline_save_then_validate_against_it(tmp_path, capsys, monkeypatch):
    assert _validate(tmp_path, "--target-bias", "0.007", "--json", str(tmp_path / "a.json")) == 0
    assert main(["baseline", "save", "latest", "-o", str(tmp_path / "base.json"), "--store", str(tmp_path / "store")]) == 0
    doc = json.loads((tmp_path / "base.json").read_text())
    assert doc["format"] == "furnace-baseline/1" and list(doc["cases"]) == ["closed-furnace-0.5 / mis-power"]
    summary = tmp_path / "gh-summary.md"
    monkeypatch.setenv("GITHUB_STEP_SUMMARY", str(summary))
    capsys.readouterr()
    rc = _validate(tmp_path, "--baseline", str(tmp_path / "base.json"), "--markdown", str(tmp_path / "c.md"),
                   "--compare-junit", str(tmp_path / "c.xml"), seed=1)
    out = capsys.readouterr().out
    assert "furnace compare" in out and "closed-furnace-0.5 / mis-power" in out
    assert rc in (0, 3), out
    md = (tmp_path / "c.md").read_text()
    assert md.startswith("## furnace compare") and "| closed-furnace-0.5 / mis-power |" in md
    assert summary.read_text() == md
    assert "<testsuite name=\"furnace-compare\"" in (tmp_path / "c.xml").read_text()
    # the --json verdict carries the same statistics: compare two of them directly
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "base.json"), "--json", str(tmp_path / "cmp.json")]) \
        in (0, 3)
    cmp = json.loads((tmp_path / "cmp.json").read_text())
    assert cmp["format"] == "furnace-compare/1" and cmp["cases"][0]["verdict"] in ("same", "inconclusive")
    # the report of the stored comparison answers its question and names what was compared
    assert main(["report", "-o", str(tmp_path / "r"), "--store", str(tmp_path / "store")]) == 0
    page = (tmp_path / "r" / "index.html").read_text()
    assert "Did anything get worse?" in page and "compare run" in page and "machine: None" not in page


def test_a_planted_bias_against_a_baseline_is_worse_and_exits_1(tmp_path, capsys):
    assert _validate(tmp_path, "--target-bias", "0.007") == 0
    assert main(["baseline", "save", "latest", "-o", str(tmp_path / "base.json"), "--store", str(tmp_path / "store")]) == 0
    rc = _validate(tmp_path, "--baseline", str(tmp_path / "base.json"), "--planted-gain", "1.02", seed=1)
    out = capsys.readouterr().out
    assert rc == 1 and "worse" in out


@pytest.mark.parametrize("args, msg", [
    (["compare", "nope.json", "nope2.json"], "no such file"),
    (["compare"], "give BASE and NEW"),
    (["baseline", "save", "latest", "-o", "x.json", "--store", "{store}"], "no run store"),
    (["validate", "--renderer", "reference:brdf", "--scenes", "closed-furnace-0.5", "--markdown", "m.md",
      "--store", "{store}"], "applies to a comparison"),
    (["validate", "--renderer", "reference:brdf", "--scenes", "closed-furnace-0.5", "--baseline", "missing.json",
      "--store", "{store}"], "no such file"),
])
def test_bad_comparisons_are_one_line(tmp_path, capsys, monkeypatch, args, msg):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "store").mkdir()
    rc = main([a.replace("{store}", str(tmp_path / "store")) for a in args])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1, err


def test_a_file_that_is_not_a_baseline_is_one_line(tmp_path, capsys):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"format": "something"}))
    assert main(["compare", str(p), str(p)]) == 2
    assert "not a furnace baseline" in capsys.readouterr().err


# ---------------------------------------------------------------- the time promise of --render
def _pairs(rng, n, ratio, sd):
    """Two sides' statistics of n interleaved batch pairs: the new side ``ratio`` x slower, each
    pair's log difference with spread ``sd`` (a common per-pair factor cancels)."""
    common = np.exp(rng.normal(0, 0.3, n))
    tb = common * np.exp(rng.normal(0, sd / math.sqrt(2), n))
    tn = ratio * common * np.exp(rng.normal(0, sd / math.sqrt(2), n))
    side = {"spp": 16, "pixels": 144}
    return {**side, "seconds": (tb * 16 * 144).tolist()}, {**side, "seconds": (tn * 16 * 144).tolist()}


def test_time_pairs_needed_is_the_fewest_that_keep_the_promise():
    from harness.compare import TIME_PROMISE, time_pairs_needed
    from harness.stats.power import detectable_bias
    rng = np.random.default_rng(7)
    b, n = _pairs(rng, 24, 1.0, 0.15)
    d = np.log(np.array(n["seconds"])) - np.log(np.array(b["seconds"]))
    sd, a, tol = d.std(ddof=1), 0.01 / 6, 0.10
    need = time_pairs_needed(b, n, a, tol)
    room = math.log1p(TIME_PROMISE * tol) - math.log1p(tol)
    assert detectable_bias(sd / math.sqrt(need), need - 1, a) <= room
    assert detectable_bias(sd / math.sqrt(need - 2), need - 3, a) > room      # (the search steps by ~2%)
    assert time_pairs_needed({**b, "seconds": b["seconds"][:1]}, n, a, tol) is None
    # twice the spread, about four times the pairs (the squared ratio of the spreads drawn, to the
    # t quantiles' change)
    b2, n2 = _pairs(rng, 24, 1.0, 0.30)
    d2 = np.log(np.array(n2["seconds"])) - np.log(np.array(b2["seconds"]))
    assert time_pairs_needed(b2, n2, a, tol) / need == pytest.approx((d2.std(ddof=1) / sd) ** 2, rel=0.15)


@pytest.mark.parametrize("ratio, worse_at_least, worse_at_most", [(1.2, 0.97, 1.0), (1.0, 0.0, 0.01)])
def test_pairs_planned_by_their_spread_keep_the_promise_and_the_level(ratio, worse_at_least, worse_at_most):
    """The rule of compare --render on draws of known truth: 24 pairs, then rounds of as many as
    time_pairs_needed asks from the spread of all pairs so far. A slowdown of twice the tolerance
    (x1.2) is worse in at least 97% of 400 draws (the promise is 99%: 398 here; the 24 pairs
    alone give 61); a renderer of the same speed is worse in at most 1% (the level, 0.01: 0)."""
    from harness.compare import time_pairs_needed
    from harness.suite.run import TIME_ROUNDS
    rng = np.random.default_rng(8)
    worse = 0
    for _ in range(400):
        b, n = _pairs(rng, 24, ratio, 0.2)
        for _ in range(TIME_ROUNDS):
            need, have = time_pairs_needed(b, n, 0.01 / 3, 0.10), len(b["seconds"])
            if need <= have:
                break
            b2, n2 = _pairs(rng, need - have, ratio, 0.2)
            b["seconds"] += b2["seconds"]
            n["seconds"] += n2["seconds"]
        base, new = _stats(rng), _stats(rng)          # (bias and variance: the two other measures of Holm's 3)
        base["seconds"], new["seconds"] = b["seconds"], n["seconds"]
        base["spp"] = new["spp"] = 16
        c = compare({"c": base}, {"c": new}, time="paired")
        worse += {m.name: m for m in c.cases[0].measures}["time"].word == "worse"
    assert worse_at_least * 400 <= worse <= worse_at_most * 400, worse


@pytest.mark.slow           # (30 s: some hundreds of timing pairs on a busy machine)
def test_compare_render_times_a_slower_renderer_as_worse_and_its_twin_not(tmp_path, capsys, monkeypatch):
    """compare --render, interleaved: the planted 20% slower renderer is worse in time (and the same
    in bias), timing pairs added where the main pairs could not keep the promise; the same renderer
    under another name is not worse."""
    from pathlib import Path
    monkeypatch.syspath_prepend(str(Path(__file__).parents[1] / "fixtures"))
    out = {}
    # (seed 1: at seed 0 the kernel's streams of 2026-12-25 draw a false "worse" in bias for two runs of
    # one renderer, its p-value just under Holm's 0.01 / 3. The level over seeds 0-39 and two scenes, from
    # benchmarks/compare_rates.py --scenarios slowed twins: 2 false bias verdicts in 80 comparisons; docs/ci.md)
    for new in ("slowed", "twin"):
        rc = main(["compare", "--render", "python:planted:correct", f"python:planted:{new}", "--scenes",
                   "closed-furnace-0.5", "--workers", "1", "--store", str(tmp_path / "s"), "--no-progress",
                   "--seed", "1", "--json", str(tmp_path / f"{new}.json")])
        out[new] = rc, json.loads((tmp_path / f"{new}.json").read_text())
    rc, doc = out["slowed"]
    m = {x["name"]: x for x in doc["cases"][0]["measures"]}
    assert rc == 1 and m["time"]["verdict"] == "worse" and m["bias"]["verdict"] == "same", m
    assert any("timing pairs" in n for n in doc["notes"]), doc["notes"]      # (24 main pairs cannot keep it)
    rc, doc = out["twin"]
    m = {x["name"]: x for x in doc["cases"][0]["measures"]}
    assert rc != 1 and m["time"]["verdict"] != "worse", m


def test_the_time_words_say_what_is_known_of_the_machines():
    """Two --json verdicts name no machine: the time is not compared, and the words do not claim
    different machines; stored runs that name the same machine say so."""
    from argparse import Namespace

    from furnace.compare import _time_mode
    args = Namespace(ignore_time=False, compare_time=False)
    m = {"cpu": "x", "cores": 2, "platform": "linux"}
    mode, why = _time_mode({}, {}, args, paired=False)
    assert mode == "not compared" and "not named on both sides" in why and "different machines" not in why
    mode, why = _time_mode({"machine": m}, {"machine": m}, args, paired=False)
    assert mode == "not compared" and "the same machine" in why
    mode, why = _time_mode({"machine": m}, {"machine": {**m, "cpu": "y"}}, args, paired=False)
    assert "on different machines" in why


def test_a_nan_error_in_the_new_run_is_worse_never_better():
    """(A NaN's comparisons are all false: "worse if |new| > |base|, else better" called it better.)"""
    st = lambda e, sp=None: {"errors": e, "variance": math.nan, "variance_se": math.nan,  # noqa: E731
                             "seconds": [1.0] * len(e), "spp": 4, "pixels": 2,
                             **({"spread_batches": sp} if sp else {})}
    for sp in (None, 3):
        c = compare({"c": st([0.0, 0.01, 0.02])}, {"c": st([0.0, math.nan, 0.1], sp)}, time="not compared")
        (m,) = [x for x in c.cases[0].measures if x.name == "bias"]
        assert m.word == "worse" and c.cases[0].word == "worse"
