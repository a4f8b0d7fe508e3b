"""The plan of a renderer that reports images only and does not declare independent pixels, and
its precision rounds, simulated: level, power, INCONCLUSIVE share and samples per verdict of the
image-mean t test, for the suite's plan where precision rounds follow (the pilot's pixels guarded
by its image means' 90% lower bound, MEANS_LCB, the planned batches sized for their spread's
FIRST_STAGE_QUANTILE; ``--first-stage 0.5``: about their expectation) or the image means' 90%
upper bound (MEANS_UCB, where no rounds follow), with the rounds capped at the bound plan's
EXTEND_MAX x or (``--own-cap``) at the plan's own. Prints one line per setting; asserts nothing.

    python benchmarks/means_plan_rule.py [--runs 400000] [--alpha 1e-3] [--bias 0] [--seed 1]
                                         [--batches 24,32,48,64] [--own-cap] [--first-stage Q]
                                         [--pixels P] [--rounds]

Each run: 8 pilot batches at 8 spp of an image of ``--pixels`` independent pixels (1 by default:
its pixels' spread is then its image means'; 144: the quick profile's 12 x 12) whose image
mean's per-sample relative variance is 1 (all scale-free), ``harness.suite.plan.plan_case`` with
the quick profile's batch choices for
such a renderer and a plan that counts samples, the planned batches drawn normal with ``bias``
(in units of the target 0.05), then the suite's precision round (Stein's two-stage test: one
round, batches_to_reach from the planned batches' spread on their B0 - 1 dof, up to the plan's
most batches) and the t test dividing by that spread on B0 - 1 dof at ``alpha`` (Holm's
strictest threshold). ``--rounds``: the rule before it (PRECISION_ROUNDS rounds, each reading the
spread of all batches so far; the test on that spread and B - 1 dof). n* = ((z_{1-a/2} +
z_{0.99}) / target)^2.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from harness.stats.distributions import norm_isf, t_sf  # noqa: E402
from harness.stats.power import detectable_bias  # noqa: E402
from harness.suite import plan as P  # noqa: E402
from harness.suite.cases import PROFILES, Case, Profile  # noqa: E402
from harness.suite.plan import EXTEND_MAX, batches_to_reach, plan_case  # noqa: E402
from harness.suite.run import PRECISION_ROUNDS  # noqa: E402

TARGET = 0.05


class _Ref:
    def __init__(self, pixels=1):
        self.value = np.full((1, pixels, 3), 1.0 / pixels)
        self.mask = np.ones((1, pixels), bool)


class _Pilot:
    """Each pixel's relative error of the image total has per-sample variance 1 / P: the image's, 1."""
    def __init__(self, rng, n=8, spp=8, pixels=1):
        self.spp, self.variances, self.skewness = spp, None, None
        e = rng.normal(0, math.sqrt(1.0 / (pixels * spp)), (n, 1, pixels, 1))
        self.means = (1.0 / pixels + e) * np.ones((n, 1, pixels, 3))
        self.seconds = np.full(n, 0.01)


def simulate(runs: int, a: float, bias: float, seed: int, bounded: bool, own_cap: bool, prof: Profile,
             stein: bool = False, pixels: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    case = Case("open-furnace-diffuse", "cmd:true {output}", ("unbiased",), 1)
    k = float(norm_isf(a / 2) + norm_isf(0.01))
    n_star = k * k / TARGET ** 2
    rejected = short = capped = 0
    used = np.empty(runs)
    ref = _Ref(pixels)
    for i in range(runs):
        p = plan_case(case, _Pilot(rng, pixels=pixels), None, ref, prof, a, TARGET, bounded=bounded)
        if own_cap:
            p = replace(p, extend=EXTEND_MAX)
        sd = math.sqrt(1.0 / p.spp)
        g = rng.normal(bias * TARGET, sd, p.batches)
        if stein:
            # the suite's rule (run.batches_needed): Stein's two stages, one round sized from the
            # planned batches' spread s1 on their B0 - 1 dof, and the test divides by s1 on
            # B0 - 1 dof (exact for normal batch means)
            B0, s = len(g), g.std(ddof=1)
            n = batches_to_reach(s, B0, a, TARGET, p.most_batches, dof=B0 - 1)
            n = p.most_batches if n is None else n
            if n > B0:
                g = np.concatenate([g, rng.normal(bias * TARGET, sd, n - B0)])
            dof = B0 - 1
        else:
            for _ in range(PRECISION_ROUNDS):
                n = batches_to_reach(g.std(ddof=1), len(g), a, TARGET, p.most_batches)
                n = p.most_batches if n is None else n
                if n <= len(g):
                    break
                g = np.concatenate([g, rng.normal(bias * TARGET, sd, n - len(g))])
            s, dof = g.std(ddof=1), len(g) - 1
        B = len(g)
        r = 2 * float(t_sf(abs(g.mean() / (s / math.sqrt(B))), dof)) <= a
        rejected += r
        short += (not r) and detectable_bias(s / math.sqrt(B), dof, a) > TARGET
        capped += B >= p.most_batches
        used[i] = B * p.spp / n_star
    return {"rejected": rejected / runs, "se": math.sqrt(max(rejected, 1) * (runs - rejected) / runs) / runs,
            "inconclusive": short / runs, "at cap": capped / runs, "samples/n* median": float(np.median(used)),
            "mean": float(used.mean()), "p90": float(np.quantile(used, 0.9))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=400000)
    ap.add_argument("--alpha", type=float, default=1e-3)
    ap.add_argument("--bias", type=float, default=0.0, help="in units of the target")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--batches", default=None, help="batch choices (default: the quick profile's)")
    ap.add_argument("--own-cap", action="store_true", help="cap the rounds at EXTEND_MAX x the plan's own batches")
    ap.add_argument("--rounds", action="store_true", help="the rounds before Stein's test: each round reads the "
                    "spread of all batches so far, and the test divides by it on B - 1 dof (liberal: 1.13x nominal)")
    ap.add_argument("--first-stage", type=float, default=None, help="size the planned batches for this lower "
                    "quantile of their spread (default: the suite's FIRST_STAGE_QUANTILE)")
    ap.add_argument("--pixels", type=int, default=1, help="independent pixels in the image (1: its pixels' spread "
                    "is its image means')")
    a = ap.parse_args()
    if a.first_stage is not None:
        P.FIRST_STAGE_QUANTILE = a.first_stage
    prof = PROFILES["quick"]
    if a.batches:
        prof = replace(prof, batch_choices_means=tuple(int(x) for x in a.batches.split(",")))
    for bounded in (False, True):
        t0 = time.perf_counter()
        r = simulate(a.runs, a.alpha, a.bias, a.seed, bounded, a.own_cap, prof, not a.rounds, a.pixels)
        name = "90% bound" if bounded else f"first stage {P.FIRST_STAGE_QUANTILE:g}" + (" (own cap)" if a.own_cap else "")
        name += f", {a.pixels} px"
        name += " (rounds)" if a.rounds else ""
        print(f"{name:18s} alpha {a.alpha:g} bias {a.bias:g} runs {a.runs}: rejected {r['rejected']:.4g} "
              f"+- {r['se']:.2g}, inconclusive {r['inconclusive']:.3%}, at the cap {r['at cap']:.3%}, samples / n* "
              f"median {r['samples/n* median']:.3f} mean {r['mean']:.3f} p90 {r['p90']:.3f} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
