"""The bench's cost fit on a renderer whose cost is known: 20 ms per call + 0.2 ms per spp of
sleep (tests/fixtures/bench_renderers.py:sleepy). A sleep is never shorter than asked, so the
fit should find at least that; how much more is this machine's load (a benchmark, not a test:
its noise must not fail CI).

    python benchmarks/cost_fit_sleepy.py [--rounds 3]
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fixtures"))

from harness.bench import BenchSettings, run_bench  # noqa: E402
from harness.renderers.spec import RendererSpec  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    res = run_bench(BenchSettings(scenes=("open-furnace-diffuse",), specs=(
        RendererSpec.parse("python:bench_renderers:sleepy"),), budget=3, rounds=a.rounds, size=8, mitsuba=False))
    fit = res["scenes"][0]["contestants"][0]["cost_fit"]
    print(f"overhead {fit['overhead_s'] * 1e3:.2f} ms per call (slept 20 ms: ratio {fit['overhead_s'] / 0.02:.2f}); "
          f"{fit['seconds_per_spp'] * 1e3:.4f} ms per spp (slept 0.2 ms: ratio {fit['seconds_per_spp'] / 2e-4:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
