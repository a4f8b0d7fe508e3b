"""The cost of a sample, for a renderer whose cost is measured: timed at the plan's spp.

The pilot (8 calls at 8 spp) and the first timing batch (32 spp) differ by 3456 samples at 12 x 12
pixels: for a renderer that draws a sample in tens of nanoseconds that is a fraction of a
millisecond, below the noise of one call's seconds. A plan that takes hundreds of spp per batch
read its seconds, and chose its batch count, from that noise. So a plan far above the timing
batch's spp is timed again, by two batches at half its spp (the first render at a size may pay
for memory it touches for the first time), and planned once more from the faster."""
from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from furnace.cli import main
from harness.suite.plan import RETIME_FACTOR, TIMING_FACTOR, render_cost


def test_the_cost_is_read_from_the_fastest_timing_batch_of_most_spp():
    pixels, overhead, per_sample = 144, 2e-3, 5e-8
    pilot = SimpleNamespace(spp=8, seconds=np.full(8, overhead + 8 * pixels * per_sample))
    exact = SimpleNamespace(spp=700, seconds=overhead + 700 * pixels * per_sample)
    cold = SimpleNamespace(spp=700, seconds=1.6 * exact.seconds)           # (the first render at that size)
    noisy = SimpleNamespace(spp=32, seconds=overhead + 32 * pixels * per_sample + 4e-4)   # (a jitter of 0.4 ms)
    for timing in ([noisy, cold, exact], [noisy, exact, cold], [exact, noisy], (exact,), exact):
        o, c = render_cost(pilot, timing, pixels)
        assert o == pytest.approx(overhead, rel=1e-9) and c == pytest.approx(per_sample, rel=1e-9)
    # the jitter alone, read from the first timing batch: the cost of a sample 3.3x too high
    o, c = render_cost(pilot, noisy, pixels)
    assert c == pytest.approx(per_sample + 4e-4 / (24 * pixels), rel=1e-9) and c > 3 * per_sample
    assert render_cost(pilot, None, pixels) == (0.0, 1.0)


def test_a_plan_far_above_the_first_timing_batch_is_timed_again_at_its_spp(tmp_path, monkeypatch, capsys):
    """``--plan`` of a renderer whose cost is measured (a ``python:`` function): sphere-light-plane,
    planned at hundreds of spp, is timed again at half its plan's spp; open-furnace-diffuse, at the
    profile's least spp, keeps its first timing batch."""
    monkeypatch.syspath_prepend(str(Path(__file__).parents[2] / "fixtures"))
    out = tmp_path / "plan.json"
    assert main(["validate", "--renderer", "python:planted:correct", "--scenes", "open-furnace-diffuse",
                 "sphere-light-plane", "--seed", "1", "--plan", "--no-progress", "--workers", "1",
                 "--store", str(tmp_path / "s"), "--json", str(out)]) == 0
    capsys.readouterr()
    plans = json.loads(out.read_text())["plans"]
    first = TIMING_FACTOR * 8
    sphere, = (p for k, p in plans.items() if k.startswith("sphere-light-plane"))
    furnace, = (p for k, p in plans.items() if k.startswith("open-furnace-diffuse"))
    assert furnace["timed_spp"] == first and furnace["spp"] < RETIME_FACTOR * first
    # (planned again from the second batch, the plan may move; the spp it was timed at stays far above)
    assert sphere["timed_spp"] >= RETIME_FACTOR * first // 2 and sphere["spp"] >= RETIME_FACTOR * first // 2
    assert sphere["predicted_seconds"] > 0
