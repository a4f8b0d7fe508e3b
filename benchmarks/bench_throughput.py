"""Paths per second of the reference tracer against Mitsuba 3, side by side.

Same scenes, same estimator: MIS (power heuristic) between light and BSDF
sampling, Russian roulette from vertex 5 with q = min(max beta, 0.95) -- the
reference variant ``mis-power`` and Mitsuba's ``path`` integrator. Box filter,
one run each after a warm-up, median of ``--repeats``. Prints ratios; asserts
nothing (speed is measured here, not in unit tests).

    python benchmarks/bench_throughput.py [--size 256] [--spp 4] [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import analytic_scenes as A  # noqa: E402
from estimators import ReferenceRenderer  # noqa: E402

SCENES = {"A: closed furnace rho 0.5": "closed-furnace-0.5", "B: plane under a sphere light": "sphere-light-plane"}


def _ours(args):
    scene_name, size, spp, seed, dtype = args
    s = A.get(scene_name).scene(size, size)
    return ReferenceRenderer("mis-power", dtype=dtype).render(s, spp, seed).seconds


def ours(scene_name, size, spp, dtype, workers, repeats):
    """Paths/s with ``workers`` processes, each rendering its share of the spp."""
    per = max(1, spp // workers)
    with ProcessPoolExecutor(workers) as ex:
        list(ex.map(_ours, [(scene_name, 16, 1, 0, dtype)] * workers))          # warm-up
        times = []
        for r in range(repeats):
            t0 = time.perf_counter()
            list(ex.map(_ours, [(scene_name, size, per, 100 * r + k, dtype) for k in range(workers)]))
            times.append(time.perf_counter() - t0)
    return size * size * per * workers / statistics.median(times)


def mitsuba(scene_name, size, spp, variant, repeats):
    import subprocess
    code = f"""
import sys, time, statistics; sys.path.insert(0, {os.path.join(os.path.dirname(__file__), '..')!r})
from harness.renderers.mitsuba import MitsubaRenderer
import analytic_scenes as A
r = MitsubaRenderer('path', variant={variant!r}, rr_depth=5)
s = A.get({scene_name!r}).scene({size}, {size})
r.render(s, 1, 0)                                    # compile / warm
ts = [r.render(s, {spp}, k).seconds for k in range({repeats})]
print(r.variant, {size}*{size}*{spp} / statistics.median(ts))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        return None, out.stderr.strip().splitlines()[-1] if out.stderr else "failed"
    v, rate = out.stdout.split()
    return float(rate), v


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    print(f"{a.size}x{a.size}, {a.spp} spp, median of {a.repeats}; reference tracer with {a.workers} processes")
    print(f"{'scene':34s} {'renderer':28s} {'Mpaths/s':>9s} {'vs llvm':>8s} {'vs scalar':>9s}")
    for label, name in SCENES.items():
        llvm, v1 = mitsuba(name, a.size, a.spp, "llvm_ad_rgb", a.repeats)
        scal, v2 = mitsuba(name, a.size, a.spp, "scalar_rgb", a.repeats)
        rows = [(f"Mitsuba {v1}", llvm), (f"Mitsuba {v2}", scal)]
        for dt in ("float64", "float32"):
            rows.append((f"reference mis-power {dt}", ours(name, a.size, a.spp, dt, a.workers, a.repeats)))
        for rname, rate in rows:
            if rate is None:
                print(f"{label:34s} {rname:28s} {'n/a':>9s}")
                continue
            r1 = f"{rate / llvm:.2f}x" if llvm else "-"
            r2 = f"{rate / scal:.2f}x" if scal else "-"
            print(f"{label:34s} {rname:28s} {rate / 1e6:9.3f} {r1:>8s} {r2:>9s}")


if __name__ == "__main__":
    main()
