"""A two-sample comparison whose sides' batch counts followed their own spreads (each side's
precision round sized from its first batches: Stein's design) reads each side's spread from
those first batches and refers the difference to the Behrens-Fisher distribution.

Given its first spread, each side's mean of all its batches is normal with variance sigma^2 / N,
whatever N that spread chose. Welch's t on all the batches divides by spreads the stopping rule
picked (a side whose first spread happened to be small stopped with it) and rejects too often."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from furnace.cli import main
from harness.compare import compare
from harness.stats import distributions as D
from harness.stats.checks import global_mean_test, two_stage_p, two_stage_terms, welch_global
from harness.stats.checks._base import _welch
from harness.stats.checks.mean import per_batch_relative
from harness.stats.power import bf_quantiles
from harness.suite.rows import Row
from harness.suite.run import batches_needed


def _images(g):
    """One batch image per value: a 1 x 2 image whose total is off by the value g (relative)."""
    g = np.asarray(g, float)
    return (1.0 + g)[:, None, None, None] * np.ones((1, 1, 2, 3))


REF, MASK = np.ones((1, 2, 3)), np.ones((1, 2), bool)


def test_the_comparison_reads_each_sides_first_batches_and_the_behrens_fisher_distribution():
    rng = np.random.default_rng(4)
    ga, gb = rng.normal(0.001, 0.01, 30), rng.normal(0.0, 0.02, 45)
    a, b = _images(ga), _images(gb)
    res = welch_global(a, b, MASK, 0.01, spread_batches=(8, 12))
    ra, _, _ = per_batch_relative(a, REF, MASK)
    rb, _, _ = per_batch_relative(b, REF, MASK)
    rel_a, rel_b = (1 + ra) / (1 + rb.mean()) - 1, (1 + rb) / (1 + rb.mean()) - 1    # (relative to b's mean)
    va, vb = np.var(rel_a[:8], ddof=1) / 30, np.var(rel_b[:12], ddof=1) / 45
    se = math.sqrt(va + vb)
    assert res.se == pytest.approx(se, rel=1e-10)
    assert res.bias == pytest.approx(float(rel_a.mean() - rel_b.mean()), rel=1e-10)
    bf = res.extra["behrens_fisher"]
    assert bf["dof"] == [7, 11] and bf["weights"] == pytest.approx([math.sqrt(va) / se, math.sqrt(vb) / se])
    assert res.p_value == pytest.approx(2 * D.bf_sf(abs(res.bias) / se, 7, 11, *bf["weights"]), rel=1e-12)
    assert res.detectable_bias == pytest.approx(bf_quantiles(0.005, 0.01, bf) * se, rel=1e-12)
    assert "first 8 and 12 of the 30 and 45 batches" in res.message and "Behrens-Fisher" in res.message
    # without first stages (or with a tolerance, where no rounds run): Welch on all the batches
    plain = welch_global(a, b, MASK, 0.01)
    assert "behrens_fisher" not in plain.extra and plain.dof == pytest.approx(
        float(_welch(rel_a[:, None], rel_b[:, None])[2][0]), rel=1e-9)
    assert "behrens_fisher" not in welch_global(a, b, MASK, 0.01, tolerance=0.01, spread_batches=(8, 12)).extra


def _level(bf: bool, runs: int = 2000, B0: int = 4, a: float = 0.05, sigma: float = 0.0224,
           target: float = 0.05, most: int = 32, seed: int = 3) -> tuple[float, float]:
    """Both sides as the suite plays them, with its own functions: B0 normal batch means, the
    precision round their image-mean row asks for (``run.batches_needed``, Stein's: 80% of the
    sides add batches here), then the two sides compared, on their first spreads by
    Behrens-Fisher (``bf``) or by Welch on all their batches. (rejection rate, share added)."""
    rng = np.random.default_rng(seed)
    rejected = added = 0
    for _ in range(runs):
        sides = []
        for _ in range(2):
            g = rng.normal(0.0, sigma, most)
            n = batches_needed(Row("c", global_mean_test(_images(g[:B0]), REF, MASK, a)), B0, a, target, most)
            added += n > B0
            sides.append(g[:n])
        ga, gb = sides
        if bf:
            d, se, w, _ = two_stage_terms(ga, gb, (B0, B0))
            p = two_stage_p(d, se, w)
        else:
            d, se, nu = _welch(ga[:, None], gb[:, None])
            p = 2 * float(D.t_sf(abs(d[0] / se[0]), nu[0]))
        rejected += p <= a
    return rejected / runs, added / (2 * runs)


def test_the_behrens_fisher_comparison_keeps_its_level_where_welch_on_all_batches_does_not():
    """At a = 0.05 over 2000 runs (se 0.0049): Behrens-Fisher on the first spreads 0.027 with this
    seed (at these 4 planned batches, 3 dof, it is conservative: N follows s1^2 only in part),
    Welch's t on all the batches 0.1005 (over 4000 runs 0.028 and 0.099; seed 4: 0.029 and
    0.114). The bound is 4 se above a; the planted rule, dividing by the spreads that decided
    when to stop, falls above it."""
    runs, a = 2000, 0.05
    half = 4 * math.sqrt(a * (1 - a) / runs)
    level, added = _level(True, runs)
    assert added > 0.5                    # (the rounds run on most sides: what the test is about)
    assert level <= a + half, level
    planted, _ = _level(False, runs)
    assert planted > a + half, planted


def _stats(errors, spread=None):
    return {"errors": list(errors), "variance": math.nan, "variance_se": math.nan, "seconds": [1.0] * len(errors),
            "spp": 4, "pixels": 2, **({"spread_batches": spread} if spread is not None else {})}


def test_furnace_compare_reads_a_stein_sides_spread_from_its_first_batches():
    rng = np.random.default_rng(8)
    gb, gn = rng.normal(0.0, 0.004, 40), rng.normal(0.0, 0.004, 60)
    one = compare({"c": _stats(gb, 20)}, {"c": _stats(gn, 24)}, target=0.01, time="not compared")
    (m,) = [x for x in one.cases[0].measures if x.name == "bias"]
    d, se, bf, _ = two_stage_terms(gn, gb, (24, 20))
    assert m.estimate == pytest.approx(d) and m.p_value == pytest.approx(two_stage_p(d, se, bf), rel=1e-12)
    assert m.detectable == pytest.approx(bf_quantiles(0.005, 0.01, bf) * se, rel=1e-12)    # (one measure: a / 1)
    assert any("Behrens-Fisher" in n for n in one.notes)
    # a baseline stored before (no spread_batches on either side): Welch on all the batches, as before
    old = compare({"c": _stats(gb)}, {"c": _stats(gn)}, target=0.01, time="not compared")
    (w,) = [x for x in old.cases[0].measures if x.name == "bias"]
    dw, sw, nu = _welch(gn[:, None], gb[:, None])
    assert w.p_value == pytest.approx(2 * float(D.t_sf(abs(dw[0] / sw[0]), nu[0])), rel=1e-12)
    assert not any("Behrens-Fisher" in n for n in old.notes)


def test_a_suite_comparison_of_a_stein_side_reads_first_spreads_and_resumes_identically(tmp_path, monkeypatch,
                                                                                       capsys):
    """A renderer that reports images only, undeclared, against our tracer: its first batches are planned
    low (FIRST_STAGE_QUANTILE) and its rounds add batches (seed 1); the comparison row reads both sides' spreads from their
    planned batches, its round is sized from them, its promise holds, and the resumed run gives
    the same rows and summaries. The undeclared side's summary for ``furnace compare`` names its
    planned batches; our tracer's (a spread pooled over its pixels) does not."""
    monkeypatch.syspath_prepend(str(Path(__file__).parents[2] / "fixtures"))
    args = ["validate", "--renderer", "python:planted:correct", "--scenes", "sphere-light-plane", "--seed", "1",
            "--against", "reference", "--no-progress", "--workers", "1", "--store", str(tmp_path / "s")]
    assert main(args + ["--json", str(tmp_path / "a.json")]) == 0
    assert main(args + ["--resume", "--json", str(tmp_path / "b.json")]) == 0
    capsys.readouterr()
    docs = [json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab"]
    assert docs[0]["results"] == docs[1]["results"] and docs[0]["case_stats"] == docs[1]["case_stats"]
    (row,) = [r for r in docs[0]["results"] if r["name"] == "welch-image-mean"]
    plans = docs[0]["plans"]
    first = [plans[c]["batches"] for c in ("sphere-light-plane / python:correct", "sphere-light-plane / mis-power")]
    assert [d + 1 for d in row["extra"]["behrens_fisher"]["dof"]] == first
    assert row["batches"] > first[0] and row["status"] == "PASS"
    assert row["detectable_at_threshold"] <= docs[0]["target_bias"]
    stats = docs[0]["case_stats"]
    assert stats["sphere-light-plane / python:correct"]["spread_batches"] == first[0]
    assert "spread_batches" not in stats["sphere-light-plane / mis-power"]


def test_a_comparison_with_one_batch_on_a_side_is_a_skip_not_a_hang():
    """One batch has no spread: before, Welch's dof came out NaN and the t quantile's root search
    never closed its bracket (a suite comparing an exact case hung)."""
    rng = np.random.default_rng(1)
    one, many = _images([0.0]), _images(rng.normal(0.0, 0.01, 6))
    for a, b in ((one, many), (many, one), (one, one)):
        for first in (None, (1, 6)):
            r = welch_global(a, b, MASK, 0.01, spread_batches=first)
            assert r.skipped and "two on each" in r.message


def test_an_exact_case_in_a_comparison_gets_two_batches_and_a_verdict(tmp_path, capsys):
    """theory's exact estimator (brdf-nrr in the open furnace) is planned at one batch; as a side of
    a comparison it gets two, and the comparison a verdict on the other side's spread."""
    assert main(["validate", "--renderer", "reference:brdf-nrr", "--scenes", "open-furnace-diffuse", "--against",
                 "reference", "--no-progress", "--workers", "1", "--store", str(tmp_path / "s"),
                 "--json", str(tmp_path / "a.json")]) == 0
    capsys.readouterr()
    doc = json.loads((tmp_path / "a.json").read_text())
    plan = doc["plans"]["open-furnace-diffuse / brdf-nrr"]
    assert plan["batches"] == 2 and plan["set_by"] == "exact: two batches (a two-sample comparison)"
    (row,) = [r for r in doc["results"] if r["name"] == "welch-image-mean"]
    assert row["status"] == "PASS" and row["batches"] == 2
    assert row["detectable_at_threshold"] <= doc["target_bias"]
