"""One core against two: the reference tracer's and Mitsuba's throughput on each, side by side.

``bench_throughput.py`` compares both renderers on both cores. This splits that ratio into the
two things it is made of: the speed of one core's work (one reference process against Mitsuba
with one thread) and how each scales to two (two processes, each rendering half the samples;
Mitsuba's thread pool with two). Same scenes, estimator and interleaved rounds as that script
(one render of each per round, half a second of quiet before each); medians over rounds, and
ratios as the median of per-round ratios. Prints; asserts nothing.

    python benchmarks/bench_scaling.py [--size 256] [--spp 32] [--rounds 5] [--dtype float32]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_throughput as T  # noqa: E402
from estimators.memory import keep_freed_memory  # noqa: E402

_ONE_THREAD = "import drjit as dr\ndr.set_thread_count({threads})\n"


class Mitsuba(T.Mitsuba):
    """bench_throughput's warm Mitsuba process, with its thread pool set to ``threads``."""

    def __init__(self, scene, size, spp, threads):
        saved = T._MITSUBA
        T._MITSUBA = _ONE_THREAD.format(threads=threads) + saved
        try:
            super().__init__(scene, size, spp, "llvm_ad_rgb")
        finally:
            T._MITSUBA = saved


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    a = ap.parse_args()
    print(f"{a.size}x{a.size}, {a.spp} spp, reference {a.dtype}, median of {a.rounds} interleaved rounds (Mpaths/s)")
    print(f"{'scene':31s} {'ours 1':>8s} {'ours 2':>8s} {'scales':>7s} {'llvm 1':>8s} {'llvm 2':>8s} {'scales':>7s} "
          f"{'1 core':>7s} {'2 cores':>8s}")
    with ProcessPoolExecutor(2, initializer=keep_freed_memory) as ex, \
            ProcessPoolExecutor(1, initializer=keep_freed_memory) as ex1:
        for label, name in T.SCENES.items():
            for pool in (ex, ex1):
                list(pool.map(T._ours, [(name, a.size, a.spp, 0, a.dtype)] * 2))     # (full-size warm-up)
            mits = {k: Mitsuba(name, a.size, a.spp, k) for k in (1, 2)}
            r: dict[str, list] = {}
            for k in range(a.rounds):
                for threads, m in mits.items():
                    time.sleep(T.SETTLE)
                    r.setdefault(f"llvm{threads}", []).append(m.rate(k))
                for key, pool, workers in (("ours1", ex1, 1), ("ours2", ex, 2)):
                    time.sleep(T.SETTLE)
                    r.setdefault(key, []).append(T.ours(pool, workers, name, a.size, a.spp, a.dtype, 1000 * k)[0])
            if any(x is None for v in r.values() for x in v):
                print(f"{label:31s} Mitsuba failed: {mits[1].error() or mits[2].error()}")
                continue
            med = {k: statistics.median(v) / 1e6 for k, v in r.items()}
            print(f"{label:31s} {med['ours1']:8.2f} {med['ours2']:8.2f} {T.paired(r['ours2'], r['ours1']):6.2f}x "
                  f"{med['llvm1']:8.2f} {med['llvm2']:8.2f} {T.paired(r['llvm2'], r['llvm1']):6.2f}x "
                  f"{T.paired(r['ours1'], r['llvm1']):6.2f}x {T.paired(r['ours2'], r['llvm2']):7.2f}x", flush=True)
            for m in mits.values():
                m.close()
    print("scales: two cores' rate over one's; 1 core / 2 cores: ours over Mitsuba llvm_ad_rgb")


if __name__ == "__main__":
    main()
