"""The bench's efficiency ratio of a renderer against its slow twin: our mis-power, and the
same estimator idling three times as long after each render (tests/fixtures/bench_renderers.py:
slow_mis_power), so the twin should be about 4x less efficient. The unit test asserts only that
the bench finds the twin significantly worse; how close the ratio comes to 4 is timing, which a
loaded machine moves (a benchmark, not a test: its noise must not fail CI).

    python benchmarks/twin_ratio.py [--repeats 3]
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fixtures"))

from harness.bench import BenchSettings, run_bench  # noqa: E402
from harness.renderers.spec import RendererSpec  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    specs = tuple(RendererSpec.parse(s) for s in ("reference:mis-power", "python:bench_renderers:slow_mis_power"))
    for k in range(a.repeats):
        res = run_bench(BenchSettings(scenes=("open-furnace-diffuse",), specs=specs, budget=8, rounds=8, size=16,
                                      mitsuba=False, workers=1, spp=512))
        pr = res["scenes"][0]["ranking"]["pairs"][0]
        print(f"run {k + 1}: {pr['worse']} is {pr['ratio']:.2f}x less efficient than {pr['better']} "
              f"(95% CI {pr['ci'][0]:.2f}-{pr['ci'][1]:.2f}; expected about 4)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
