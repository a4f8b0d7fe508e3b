"""The level of a two-sample comparison between two runs whose batch counts came from their own
image means' spread (each side a renderer that reports images only, undeclared: its one-sample
bias test's precision round, Stein's, sized from its planned batches' spread), simulated. Prints
the rejection rate of Welch's test on all the batches, of Welch's on the planned batches'
spreads, and of the harness's test (Behrens-Fisher on the planned batches' spreads:
``checks.two_stage_terms`` / ``two_stage_p``, what ``furnace compare`` and the suite's
comparisons use since 2026-12-25); asserts nothing.

    python benchmarks/welch_two_stage.py [--runs 40000] [--alpha 0.01] [--seed 1] [--planned 24] [--spread 1]

Each run, each side: ``--planned`` normal batch means (no bias, per-batch spread such that the
round typically doubles them at ``--spread 1``: the regime of a plan whose first batches are
sized low; 0.5: few rounds; 1.5: the round adds 3-4x), the round ``batches_to_reach`` asks for on the planned batches' dof
(capped at 8x), then both sides compared: the difference of their means over
sqrt(s_a^2 / N_a + s_b^2 / N_b), with each side's spread from all its batches (on
Welch-Satterthwaite dof: what the comparisons used before) or from its planned batches alone
(Welch-Satterthwaite dof, or the Behrens-Fisher distribution). Welch's t on the planned spreads is
not exact either: the round makes s^2 / N nearly the same on every run, so the statistic is a
normal times the root of the mean of two inverse chi2 variables, wider than Welch's t. That is
the Behrens-Fisher distribution's own case (each side's mean is independent of its first spread,
whatever N that spread chose): exact where N follows s1^2, conservative where N is fixed.
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from harness.stats.checks import two_stage_p, two_stage_terms  # noqa: E402
from harness.stats.distributions import t_sf  # noqa: E402
from harness.stats.power import t_isf  # noqa: E402
from harness.suite.plan import batches_to_reach  # noqa: E402

TARGET = 0.05


def _welch_p(d, va, vb, da, db):
    se = math.sqrt(va + vb)
    nu = (va + vb) ** 2 / (va ** 2 / da + vb ** 2 / db)
    return 2 * float(t_sf(abs(d / se), nu))


def simulate(runs: int, a: float, seed: int, B0: int, spread: float = 1.0) -> tuple[float, float, float]:
    rng = np.random.default_rng(seed)
    q = float(t_isf(a / 2, B0 - 1) + t_isf(0.01, B0 - 1))
    sigma = spread * TARGET * math.sqrt(2 * B0) / q
    all_, first, bf = 0, 0, 0
    for _ in range(runs):
        sides = []
        for _ in range(2):
            g = rng.normal(0.0, sigma, B0)
            s1 = float(g.std(ddof=1))
            n = batches_to_reach(s1, B0, a, TARGET, 8 * B0, dof=B0 - 1) or 8 * B0
            if n > B0:
                g = np.concatenate([g, rng.normal(0.0, sigma, n - B0)])
            sides.append((g, s1))
        (ga, s1a), (gb, s1b) = sides
        d = float(ga.mean() - gb.mean())
        all_ += _welch_p(d, ga.var(ddof=1) / len(ga), gb.var(ddof=1) / len(gb), len(ga) - 1, len(gb) - 1) <= a
        first += _welch_p(d, s1a ** 2 / len(ga), s1b ** 2 / len(gb), B0 - 1, B0 - 1) <= a
        dd, se, w, _ = two_stage_terms(ga, gb, (B0, B0))
        bf += two_stage_p(dd, se, w) <= a
    return all_ / runs, first / runs, bf / runs


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=40000)
    ap.add_argument("--alpha", type=float, default=0.01)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--planned", type=int, default=24)
    ap.add_argument("--spread", type=float, default=1.0)
    a = ap.parse_args()
    x, y, z = simulate(a.runs, a.alpha, a.seed, a.planned, a.spread)
    se = math.sqrt(a.alpha * (1 - a.alpha) / a.runs)
    print(f"alpha {a.alpha:g}, {a.runs} runs, seed {a.seed}, {a.planned} planned batches a side, spread "
          f"{a.spread:g}: Welch on all the batches {x:.5f} ({x / a.alpha:.2f}x), Welch on the planned "
          f"batches' spreads {y:.5f} ({y / a.alpha:.2f}x), Behrens-Fisher on them (the harness's) {z:.5f} "
          f"({z / a.alpha:.2f}x); +- {se:.5f} ({se / a.alpha:.2f}x) at the nominal level")


if __name__ == "__main__":
    main()
