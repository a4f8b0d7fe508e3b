"""What "skip what a scene doesn't need" buys: the same estimator on each
scene three ways --

* ``general, flags off``: the general loop with every feature flag of the
  compiled scene at its general value (environment lookups, light selection
  with one light, shadow rays where visibility is certain);
* ``general``: the general loop with the flags on (``kernel="general"``);
* ``auto``: what ``ReferenceRenderer`` runs by default, the struct-of-arrays
  kernel of ``estimators.fast`` on scenes of its class (Lambertian or black
  surfaces, area lights only), the general loop elsewhere.

Prints seconds and speed-ups; asserts nothing. The three draw different random
numbers, so their images differ by noise; that they agree in distribution is
tested in ``tests/estimators/fast/test_kernel.py`` and ``tests/estimators/test_tracer.py``.

    python benchmarks/bench_specialisation.py [--size 64] [--spp 16] [--variant mis-power]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import analytic_scenes as A  # noqa: E402
from estimators import applicable, get_variant  # noqa: E402
from harness.renderers.reference import ReferenceRenderer  # noqa: E402

CONFIGS = {"general, flags off": dict(specialise=False), "general": dict(kernel="general"), "auto": {}}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--variant", default="mis-power")
    ap.add_argument("--dtype", default="float64", choices=["float64", "float32"])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(f"{a.variant}, {a.dtype}, {a.size}x{a.size}, {a.spp} spp, median of {a.repeats} (seconds)")
    print(f"{'scene':22s} {'general, flags off':>19s} {'general':>9s} {'auto':>9s} {'kernel':>8s} "
          f"{'flags':>7s} {'auto':>7s}")
    for name in A.names():
        s = A.get(name).scene(a.size, a.size)
        if not applicable(s, get_variant(a.variant))[0]:
            continue
        t, kernel = {}, None
        for label, kw in CONFIGS.items():
            r = ReferenceRenderer(a.variant, dtype=a.dtype, **kw)
            r.render(s.with_resolution(8, 8), 1, 0)
            runs = [r.render(s, a.spp, 7 + k) for k in range(a.repeats)]
            t[label] = statistics.median(b.seconds for b in runs)
            kernel = runs[0].meta["kernel"]
        off = t["general, flags off"]
        print(f"{name:22s} {off:19.3f} {t['general']:9.3f} {t['auto']:9.3f} {kernel:>8s} "
              f"{off / t['general']:6.2f}x {off / t['auto']:6.1f}x")


if __name__ == "__main__":
    main()
