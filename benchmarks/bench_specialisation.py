"""What "skip what a scene doesn't need" buys: the same estimator on each
scene with the compiled scene's feature flags on (specialised) and off
(general: environment lookups, light selection with one light, shadow rays
where visibility is certain, every material kernel considered).

    python benchmarks/bench_specialisation.py [--size 64] [--spp 8] [--variant mis-power]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402

import analytic_scenes as A  # noqa: E402
from estimators import ReferenceRenderer, applicable, get_variant  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--variant", default="mis-power")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(f"{a.variant}, {a.size}x{a.size}, {a.spp} spp, median of {a.repeats}")
    print(f"{'scene':22s} {'general s':>10s} {'specialised s':>14s} {'speed-up':>9s}  same image")
    for name in A.names():
        s = A.get(name).scene(a.size, a.size)
        if not applicable(s, get_variant(a.variant))[0]:
            continue
        t = {}
        imgs = {}
        for spec in (False, True):
            r = ReferenceRenderer(a.variant, specialise=spec)
            r.render(s.with_resolution(8, 8), 1, 0)
            runs = [r.render(s, a.spp, 7) for _ in range(a.repeats)]
            t[spec] = statistics.median(b.seconds for b in runs)
            imgs[spec] = runs[0].mean
        # the flags change which random numbers are drawn, so images differ by noise only
        rel = float(np.abs(imgs[True].mean() / imgs[False].mean() - 1))
        print(f"{name:22s} {t[False]:10.3f} {t[True]:14.3f} {t[False] / t[True]:8.2f}x  mean differs by {rel:.1e}")


if __name__ == "__main__":
    main()
