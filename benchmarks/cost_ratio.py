"""Samples per verdict against the information limit, from a verdict's JSON.

For a bias test at Holm's strictest threshold alpha/m with 99% power, the fewest samples any
test can use is a z test's with known variance: n* = ((z_{1-alpha/2m} + z_{0.99}) sigma /
target)^2, sigma the per-sample standard deviation of the relative image-mean statistic. From
each image-mean row of the JSON: sigma = se sqrt(batches x spp), so the ratio used / n* is
(target / ((z_{1-alpha/2m} + z_{0.99}) se))^2 -- recomputed here from se, batches and spp alone.

    python benchmarks/cost_ratio.py verdict.json [more.json ...]
"""
from __future__ import annotations

import json
import math
import sys

from harness.stats.distributions import norm_isf


def ratios(doc: dict) -> list:
    rows = doc["results"]
    alpha, target = doc["alpha"], doc.get("settings", {}).get("tolerance") or doc["target_bias"]
    m = sum(1 for r in rows if r["status"] != "SKIP" and (r.get("alpha") or 0) > 0)
    plans = doc.get("plans", {})
    out = []
    for r in rows:
        if r["name"] != "image-mean" or r["status"] == "SKIP" or not r.get("se"):
            continue
        # the row's own threshold where the JSON has it (Holm's strictest of its look), else alpha / m
        a = r.get("threshold") or alpha / m
        k = norm_isf(a / 2) + norm_isf(0.01)
        n_used = r["batches"] * r["spp"]
        sigma = r["se"] * math.sqrt(n_used)
        n_star = (k * sigma / target) ** 2
        out.append((r["case"], r["status"], r["batches"], r["spp"], n_used / n_star,
                    plans.get(r["case"], {}).get("set_by")))
    return out


def main(argv) -> int:
    pooled = []
    for path in argv:
        doc = json.load(open(path))
        rs = ratios(doc)
        print(f"{path}: {len(rs)} image-mean rows")
        for case, status, b, spp, q, by in sorted(rs, key=lambda x: -x[4]):
            print(f"  {q:10.2f}x  {b:4d} x {spp:6d}  {status:12s} {case}" + (f"  (spp set by {by})" if by else ""))
        qs = sorted(q for *_, q, by in rs if by in (None, "image-mean"))
        if qs:
            med = qs[len(qs) // 2]
            print(f"  where the image-mean test binds ({len(qs)}): median {med:.2f}x, range {qs[0]:.2f}x to {qs[-1]:.2f}x")
        pooled += qs
    if len(argv) > 1 and pooled:
        pooled.sort()
        q = [pooled[int(f * (len(pooled) - 1))] for f in (0.5, 0.9)]
        print(f"all {len(argv)} files, where the image-mean test binds ({len(pooled)} rows): median {q[0]:.2f}x, "
              f"90th percentile {q[1]:.2f}x, {sum(x <= 1.3 for x in pooled)} of {len(pooled)} at most 1.3x, "
              f"range {pooled[0]:.2f}x to {pooled[-1]:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
