"""The level of the bench's mean-bias test far in its tail, on a heavy-tailed estimator's own
samples. Prints a table; asserts nothing.

A default bench judges about 90 contestants, two tests each, by Holm at alpha = 0.01: its
smallest p-value must be below 0.01 / 180 = 5.6e-5, a level no run over seeds can measure. Here
the benches are simulated instead. Our tracer renders ggx-furnace / light (a light sample that
lands in the GGX lobe's peak is a rare, large one) at 1 spp many times; its relative samples
x / closed form, rescaled to mean 1 exactly, are the distribution. Each simulated bench draws
``--spp`` of them for each of 16 x 16 pixels and 8 rounds and runs both tests:

* the bench's test since 2026-12-25, the suite's image-mean test with its spread pooled over the
  independent pixels and Johnson's skewness correction (``checks.global_mean_test``);
* the test before it, a t test on 7 dof over the 8 rounds' mean relative errors.

Resampling keeps the samples' tail up to the largest one rendered, and treats the pixels as
alike and independent. It does not model a bias; power is measured over real benches
(``tests/harness/bench/test_calibration_slow.py``).

    python benchmarks/bench_bias_tail.py [--spp 32] [--sims 100000] [--seed 0]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
import analytic_scenes as A  # noqa: E402
from estimators import get_variant  # noqa: E402
from estimators.render import render_sums  # noqa: E402
from harness.renderers.spec import RendererSpec  # noqa: E402
from harness.stats import checks  # noqa: E402
from harness.stats.distributions import t_sf  # noqa: E402
from harness.suite.applicability import reference_for  # noqa: E402

SIZE, ROUNDS = 16, 8
LEVELS = (0.01 / 180, 1e-3, 1e-2)


def samples(renders: int) -> np.ndarray:
    """Relative samples of ggx-furnace / light: 1-spp renders, each pixel-channel over its closed form."""
    entry = A.get("ggx-furnace")
    s = entry.scene(SIZE, SIZE)
    ref = reference_for(entry, s, RendererSpec.parse("reference:light").config())
    w = ref.mask[..., None] & (ref.value > 0)
    cfg = get_variant("light")
    return np.concatenate([render_sums(s, cfg, 1, 10_000 + k)[0][w] / ref.value[w] for k in range(renders)])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--sims", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--renders", type=int, default=4000, help="1-spp renders the distribution is drawn from")
    a = ap.parse_args()
    t0 = time.perf_counter()
    x = samples(a.renders)
    c = x - x.mean()
    print(f"ggx-furnace / light: {x.size} relative samples ({time.perf_counter() - t0:.0f} s), mean {x.mean():.4f}, "
          f"variance {x.var():.3f}, skewness {(c ** 3).mean() / x.var() ** 1.5:.1f}, largest {x.max():.1f}")
    x = x / x.mean()                       # the resampled distribution's mean is 1: no bias
    rng = np.random.default_rng(a.seed)
    ones, mask = np.ones((SIZE, SIZE, 1)), np.ones((SIZE, SIZE), bool)
    new, old = np.zeros(len(LEVELS), int), np.zeros(len(LEVELS), int)
    for _ in range(a.sims):
        m = x[rng.integers(0, x.size, (ROUNDS, SIZE * SIZE, a.spp))].mean(axis=2).reshape(ROUNDS, SIZE, SIZE, 1)
        p_new = checks.global_mean_test(m, ones, mask, 0.01, independent_pixels=True).p_value
        g = m.reshape(ROUNDS, -1).mean(axis=1) - 1.0
        p_old = 2 * t_sf(abs(g.mean()) / (g.std(ddof=1) / math.sqrt(ROUNDS)), ROUNDS - 1)
        new += [p_new < lv for lv in LEVELS]
        old += [p_old < lv for lv in LEVELS]
    print(f"{a.sims} simulated benches, {SIZE}x{SIZE} px, {ROUNDS} rounds of {a.spp} spp, no bias; rejections:")
    print(f"{'level':>10s} {'expected':>9s} {'pooled, Johnson':>16s} {'t over rounds':>14s}")
    for k, lv in enumerate(LEVELS):
        print(f"{lv:10.3g} {lv * a.sims:9.1f} {new[k]:16d} {old[k]:14d}")


if __name__ == "__main__":
    main()
