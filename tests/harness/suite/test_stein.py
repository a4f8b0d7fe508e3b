"""Stein's two-stage test: where the image-mean test reads the image means alone and precision
rounds added batches, its spread comes from the batches before the rounds, on their dof.

The rounds size themselves from the spread alone, so for normal batch means the mean of all the
batches is independent of that first spread and of how many batches were added: the statistic is
t on B0 - 1 dof exactly. Dividing by the spread of all the batches instead (the rule before) lets
the stopping rule pick the small spreads: a case whose first spread happens to be small stops with
it, and the test rejects too often."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from furnace.cli import main
from harness.stats.checks import JOHNSON_MIN_BATCHES, global_mean_test
from harness.stats.checks.mean import _johnson_p_of, _third_cumulant, per_batch_relative
from harness.stats.distributions import t_sf
from harness.suite.rows import Row
from harness.suite.run import batches_needed


def _images(g):
    """One batch image per value: a 1 x 2 image whose total is off by the value g (relative)."""
    g = np.asarray(g, float)
    return (1.0 + g)[:, None, None, None] * np.ones((1, 1, 2, 3))


REF, MASK = np.ones((1, 2, 3)), np.ones((1, 2), bool)


@pytest.mark.parametrize("B", [20, 40])          # (below and above JOHNSON_MIN_BATCHES)
def test_the_image_mean_test_reads_its_spread_from_the_first_batches(B):
    rng = np.random.default_rng(11)
    g = rng.normal(0.002, 0.01, B)
    B0 = 8
    res = global_mean_test(_images(g), REF, MASK, 0.01, spread_batches=B0)
    rel, _, _ = per_batch_relative(_images(g), REF, MASK)
    s1 = float(np.std(rel[:B0], ddof=1))
    assert res.se == pytest.approx(s1 / math.sqrt(B), rel=1e-12)
    assert res.dof == B0 - 1 and res.bias == pytest.approx(float(rel.mean()), rel=1e-12)
    assert res.extra["spread_batches"] == B0 and f"the first {B0} of the {B} batches" in res.message
    if B >= JOHNSON_MIN_BATCHES:
        s0 = float(np.max(np.abs(rel)))
        skew = _third_cumulant(rel / s0) / float(np.var(rel / s0, ddof=1)) ** 1.5
        want = _johnson_p_of(float(rel.mean()) / s0, (s1 / s0) ** 2, skew * (s1 / s0) ** 3, B, B0 - 1, 0.0)
    else:
        want = 2 * float(t_sf(abs(float(rel.mean())) / (s1 / math.sqrt(B)), B0 - 1))
    assert res.p_value == pytest.approx(want, rel=1e-9)
    # no rounds (B0 = B) or none given: the spread of all the batches, as always
    for same in (None, B, B + 5):
        r = global_mean_test(_images(g), REF, MASK, 0.01, spread_batches=same)
        assert r.dof == B - 1 and "spread_batches" not in r.extra
        assert r.se == pytest.approx(float(np.std(rel, ddof=1)) / math.sqrt(B), rel=1e-12)


def test_a_spread_pooled_over_independent_pixels_keeps_its_own_dof():
    """Where the pixels' pooled spread is used, its dof are P (B - 1) and the rounds' effect on it
    is small: the first batches' spread is not taken."""
    rng = np.random.default_rng(5)
    B, P = 30, 64
    means = 1.0 + rng.normal(0.0, 0.05, (B, 8, 8, 1)) * np.ones((1, 1, 1, 3))
    ref, mask = np.ones((8, 8, 3)), np.ones((8, 8), bool)
    a = global_mean_test(means, ref, mask, 0.01, independent_pixels=True)
    b = global_mean_test(means, ref, mask, 0.01, independent_pixels=True, spread_batches=10)
    assert a.assumes_independent_pixels and a.dof > P
    assert (b.se, b.dof, b.p_value) == (a.se, a.dof, a.p_value) and "spread_batches" not in b.extra


def test_the_round_is_sized_on_the_first_batches_dof_and_asks_once():
    """The round after B0 image means: the fewest batches (on the rounds' grid) at which the first
    spread on B0 - 1 dof detects the target; at them, the row asks for nothing more."""
    from harness.stats.power import detectable_bias
    rng = np.random.default_rng(2)
    B0, a, target, most = 8, 1e-3, 0.01, 400
    g = rng.normal(0.0, 0.01, most)
    first = global_mean_test(_images(g[:B0]), REF, MASK, a)
    s1 = float(first.se) * math.sqrt(B0)
    n = batches_needed(Row("c", first), B0, a, target, most)
    assert B0 < n < most
    assert detectable_bias(s1 / math.sqrt(n), B0 - 1, a) <= target
    grid = [B0]
    while grid[-1] < n:
        grid.append(grid[-1] + max(1, grid[-1] // 32))
    assert grid[-1] == n and detectable_bias(s1 / math.sqrt(grid[-2]), B0 - 1, a) > target
    after = global_mean_test(_images(g[:n]), REF, MASK, a, spread_batches=B0)
    assert after.detectable_bias <= target and batches_needed(Row("c", after), n, a, target, most) == n


def _level(stein: bool, runs: int = 4000, B0: int = 4, a: float = 0.05, sigma: float = 0.0224,
           target: float = 0.05, most: int = 32, seed: int = 3) -> tuple[float, float]:
    """The two stages as the suite plays them, with its own functions: B0 normal batch means, the
    precision round that their row asks for (``run.batches_needed``: about 12 batches on average
    here, 80% of the runs add some), then the image-mean test on all of them, its spread from the
    first B0 (``stein``) or from all. Returns (rejection rate at ``a``, share of runs that added)."""
    rng = np.random.default_rng(seed)
    rejected = added = 0
    for _ in range(runs):
        g = rng.normal(0.0, sigma, most)
        first = global_mean_test(_images(g[:B0]), REF, MASK, a)
        n = batches_needed(Row("c", first), B0, a, target, most)
        added += n > B0
        res = global_mean_test(_images(g[:n]), REF, MASK, a, spread_batches=B0 if stein else None)
        rejected += res.p_value <= a
    return rejected / runs, added / runs


def test_steins_test_keeps_its_level_where_the_spread_of_all_batches_does_not():
    """At a = 0.05 over 4000 runs (se 0.0034): Stein's 0.0435 with this seed (0.0492 +- 0.0011
    over 40,000), the spread of all the batches 0.073 (0.081 over 40,000). The bounds are 4 se
    either side of a; the planted rule, dividing by the spread that decided when to stop, falls
    above them."""
    runs, a = 4000, 0.05
    half = 4 * math.sqrt(a * (1 - a) / runs)
    level, added = _level(True, runs)
    assert added > 0.5                    # (the rounds run in most cases: what the test is about)
    assert a - half <= level <= a + half, level
    planted, _ = _level(False, runs)
    assert planted > a + half, planted


def test_a_validate_run_takes_the_spread_of_its_planned_batches_and_resumes_identically(tmp_path, monkeypatch,
                                                                                        capsys):
    """A renderer that reports images only, undeclared: its first batches are planned low
    (FIRST_STAGE_QUANTILE), its precision round adds batches (seed 1), and its image-mean row's
    spread and dof are those of the planned batches; the resumed run gives the same row."""
    monkeypatch.syspath_prepend(str(Path(__file__).parents[2] / "fixtures"))
    args = ["validate", "--renderer", "python:planted:correct", "--scenes", "sphere-light-plane", "--seed", "1",
            "--no-progress", "--workers", "1", "--store", str(tmp_path / "s")]
    assert main(args + ["--json", str(tmp_path / "a.json")]) == 0
    assert main(args + ["--resume", "--json", str(tmp_path / "b.json")]) == 0
    capsys.readouterr()
    docs = [json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab"]
    rows = [[r for r in d["results"] if r["name"] == "image-mean"] for d in docs]
    assert rows[0] == rows[1] and len(rows[0]) == 1
    (row,), (plan,) = rows[0], docs[0]["plans"].values()
    assert row["batches"] > plan["batches"] >= 2
    assert row["dof"] == plan["batches"] - 1 and row["extra"]["spread_batches"] == plan["batches"]
    assert row["status"] == "PASS" and row["detectable_at_threshold"] <= docs[0]["target_bias"]
