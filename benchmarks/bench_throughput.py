"""Paths per second of the reference tracer against Mitsuba 3, side by side.

Same scenes, same estimator: MIS (power heuristic) between light and BSDF
sampling, Russian roulette from vertex 5 with q = min(max beta, 0.95) -- the
reference variant ``mis-power`` and Mitsuba's ``path`` integrator. Box filter,
both cores (Mitsuba's thread pool; two reference processes, each rendering
half the samples). The machine's speed drifts by 10-20% from minute to
minute, so the renderers are timed in interleaved rounds -- one render of
each per round, each after half a second of quiet -- and the table gives
the median over rounds with the range, and ratios as the median over rounds
of the per-round ratio. Prints; asserts nothing (speed is measured here, not
in unit tests).

Each of our rows names the kernel and the shortcuts the scene let it take
(``FastTracer.shortcuts``). On A those include the constant light terms: between
two points of the enclosing sphere light sampling's G / p_l and a BSDF hit's MIS
ratio are constants, so our kernel computes no light-sampling geometry there,
which Mitsuba does. On B they include the dark pixels: 46% of its pixels see
nothing, and our kernel traces none of their rays, which Mitsuba traces.
``--like-for-like`` (formerly ``--computed-light-terms``) adds rows on both
scenes with that work done: the light terms computed from the sampled points,
every pixel traced.

    python benchmarks/bench_throughput.py [--size 256] [--spp 32] [--rounds 5] [--like-for-like]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

import analytic_scenes as A  # noqa: E402
from estimators.memory import keep_freed_memory  # noqa: E402
from estimators.render import tracer_for  # noqa: E402
from harness.renderers.reference import ReferenceRenderer  # noqa: E402

SCENES = {"A: closed furnace rho 0.5": "closed-furnace-0.5", "B: plane under a sphere light": "sphere-light-plane"}
SETTLE = 0.5
"""Seconds of quiet before every timed render, the same for every renderer: a reference run
started the moment a Mitsuba render returned was once 22% slower than the runs after it."""

_MITSUBA = """
import json, sys
sys.path.insert(0, {root!r})
from harness.renderers.mitsuba import MitsubaRenderer
import analytic_scenes as A
r = MitsubaRenderer('path', variant={variant!r}, rr_depth=5)
s = A.get({scene!r}).scene({size}, {size})
r.render(s, 1, 0)                                    # compile / warm
for line in sys.stdin:                               # one timed render per request
    b = r.render(s, {spp}, int(line))
    print(json.dumps([r.variant, b.seconds]), flush=True)
"""


class Mitsuba:
    """A warm Mitsuba process that renders on request (so JIT compilation is not timed)."""

    def __init__(self, scene, size, spp, variant):
        code = _MITSUBA.format(root=ROOT, variant=variant, scene=scene, size=size, spp=spp)
        self.p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        self.paths = size * size * spp
        self.variant = None

    def rate(self, seed):
        if self.p.poll() is not None:
            return None
        self.p.stdin.write(f"{seed}\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            return None
        self.variant, seconds = json.loads(line)
        return self.paths / seconds

    def error(self):
        err = self.p.stderr.read().strip().splitlines() if self.p.poll() is not None else []
        return err[-1] if err else "failed"

    def close(self):
        if self.p.poll() is None:
            self.p.stdin.close()
            self.p.wait(timeout=60)


def _ours(args):
    scene_name, size, spp, seed, dtype, skips = args
    s = A.get(scene_name).scene(size, size)
    r = ReferenceRenderer("mis-power", dtype=dtype)
    tracer = tracer_for(s, r.config)            # (the one ``render`` uses: kept per process)
    if hasattr(tracer, "lean"):
        # ``skips=False``: the work Mitsuba does, which the scene lets our kernel skip, done: the
        # enclosure's light terms computed from the sampled points, and every pixel traced (the
        # flags as the tracer set them, or off)
        own = tracer.__dict__.setdefault("_bench_flags", (tracer.lean, tracer.nee_const, tracer.dark))
        tracer.lean, tracer.nee_const, tracer.dark = (own if skips else (False, False, None))
    b = r.render(s, spp, seed)
    # which kernel ran, and the shortcuts the scene let it take (FastTracer.shortcuts): on A the
    # constant light terms mean no light-sampling geometry is computed, on B the pixels that see
    # nothing are not traced; Mitsuba does both
    short = getattr(tracer, "shortcuts", ())
    kernel = b.meta["kernel"]
    return b.seconds, f"{kernel}: {', '.join(short)}" if short else kernel, keep_freed_memory()


def ours(ex, workers, scene_name, size, spp, dtype, seed, skips=True):
    """Paths/s with ``workers`` processes, each rendering its share of the spp (wall time)."""
    per = max(1, spp // workers)
    t0 = time.perf_counter()
    out = list(ex.map(_ours, [(scene_name, size, per, seed + k, dtype, skips) for k in range(workers)]))
    return size * size * per * workers / (time.perf_counter() - t0), out[0][1], out[0][2]


def paired(x, y):
    """Median over rounds of x / y: renders of one round run seconds apart, so the per-round
    ratio cancels the machine's slower drift, which a ratio of medians would not."""
    return statistics.median(a / b for a, b in zip(x, y))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--like-for-like", "--computed-light-terms", dest="like_for_like", action="store_true",
                    help="also time our tracer doing the work Mitsuba does that the scene lets it skip: the "
                         "enclosure's light terms computed from the sampled points (A), every pixel traced "
                         "(B); two more rows on each scene")
    a = ap.parse_args()
    plain_rows = [(dt, True) for dt in ("float64", "float32")]
    print(f"{a.size}x{a.size}, {a.spp} spp, median of {a.rounds} interleaved rounds; "
          f"reference tracer with {a.workers} processes")
    print(f"{'scene':31s} {'renderer':72s} {'Mpaths/s':>9s} {'range':>13s} {'vs llvm':>8s} {'vs scalar':>9s}")
    # the workers keep freed arrays for reuse, as the furnace command's processes do (estimators.memory)
    with ProcessPoolExecutor(a.workers, initializer=keep_freed_memory) as ex:
        for label, name in SCENES.items():
            ours_rows = plain_rows + ([(dt, False) for dt in ("float64", "float32")] if a.like_for_like else [])
            list(ex.map(_ours, [(name, 16, 1, 0, dt, c) for dt, c in ours_rows for _ in range(a.workers)]))
            mits = {v: Mitsuba(name, a.size, a.spp, v) for v in ("llvm_ad_rgb", "scalar_rgb")}
            rates: dict[str, list] = {}
            names: dict[str, str] = {}
            for r in range(a.rounds):
                for v, m in mits.items():
                    time.sleep(SETTLE)
                    x = m.rate(r)
                    rates.setdefault(v, []).append(x)
                    names[v] = f"Mitsuba {m.variant or v}"
                for dt, c in ours_rows:
                    time.sleep(SETTLE)
                    x, kernel, allocator = ours(ex, a.workers, name, a.size, a.spp, dt, 1000 * r, c)
                    key = dt if c else f"{dt}, like for like"
                    rates.setdefault(key, []).append(x)
                    names[key] = f"reference mis-power {dt} ({kernel})"
            med = {k: (statistics.median(v) if None not in v else None) for k, v in rates.items()}
            for k, v in rates.items():
                if med[k] is None:
                    print(f"{label:31s} {names[k]:72s} {'n/a':>9s}  {mits[k].error() if k in mits else ''}")
                    continue
                r1 = f"{paired(v, rates.get('llvm_ad_rgb')):.2f}x" if med.get("llvm_ad_rgb") else "-"
                r2 = f"{paired(v, rates.get('scalar_rgb')):.2f}x" if med.get("scalar_rgb") else "-"
                rng = f"{min(v) / 1e6:.2f}-{max(v) / 1e6:.2f}"
                print(f"{label:31s} {names[k]:72s} {med[k] / 1e6:9.3f} {rng:>13s} {r1:>8s} {r2:>9s}")
            for m in mits.values():
                m.close()
    print(f"reference tracer's allocator thresholds: {allocator} (estimators.memory; FURNACE_MALLOC=system leaves them)")


if __name__ == "__main__":
    main()
