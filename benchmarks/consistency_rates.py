"""How often the consistency verdict says what is true: each planted closed-furnace sampler of
tests/fixtures/planted.py (a clamp decaying as N^-1/2, a start-up bias as 1/N, a fixed clamp, an
unbiased one) judged with ``--consistent`` over many seeds; prints the verdicts' counts and the
fitted rates.

    python benchmarks/consistency_rates.py [--seeds 20] [--scene closed-furnace-0.9] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fixtures"))

FIXTURES = {"decaying_clamp": "CONSISTENT", "startup_bias": "CONSISTENT", "fixed_clamp": "INCONSISTENT",
            "unbiased_furnace": "UNBIASED"}


def one(job):
    name, seed, scene = job
    import furnace
    import planted
    with tempfile.TemporaryDirectory() as d:
        v = furnace.validate(getattr(planted, name), [scene], consistent=True, store=d, diagnostics=False,
                             seed=seed, workers=1)
    r = next(r for r in v.verdict.rows if r.check.name == "consistency")
    x = r.check.extra
    return {"fixture": name, "seed": seed, "status": r.status, "verdict": x.get("verdict", r.status),
            "rate": x.get("rate"), "rate_range": x.get("rate_range"), "c0": r.check.bias, "spp": r.spp,
            "batches": r.batches, "reason": r.reason, "message": r.check.message}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--scene", default="closed-furnace-0.9")
    ap.add_argument("--fixtures", nargs="+", default=list(FIXTURES))
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    jobs = [(f, s, a.scene) for f in a.fixtures for s in range(a.seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(os.cpu_count()) as ex:
        out = list(ex.map(one, jobs))
    print(f"{len(jobs)} runs in {time.perf_counter() - t0:.0f} s on {a.scene}")
    for f in a.fixtures:
        rs = [r for r in out if r["fixture"] == f]
        n = Counter(r["verdict"] for r in rs)
        rates = sorted(r["rate"] for r in rs if r["verdict"] == "CONSISTENT")
        right = n[FIXTURES[f]]
        med = f", median rate {rates[len(rates) // 2]:.2f} (range {rates[0]:.2f} to {rates[-1]:.2f})" if rates else ""
        print(f"{f:18s} expected {FIXTURES[f]:12s} {right}/{len(rs)} right; "
              + ", ".join(f"{k} {v}" for k, v in sorted(n.items())) + med)
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
