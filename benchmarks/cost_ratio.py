"""Samples per verdict against the information limit, from a verdict's JSON.

For a bias test at Holm's strictest threshold alpha/m with 99% power, the fewest samples any
test can use is a z test's with known variance: n* = ((z_{1-alpha/2m} + z_{0.99}) sigma /
target)^2, sigma the per-sample standard deviation of the relative image-mean statistic. From
each image-mean row of the JSON: sigma = se sqrt(batches x spp), so the ratio used / n* is
(target / ((z_{1-alpha/2m} + z_{0.99}) se))^2 -- recomputed here from se, batches and spp alone.

    python benchmarks/cost_ratio.py verdict.json [more.json ...]
    python benchmarks/cost_ratio.py --by-case verdict.json [more.json ...]

``--by-case``: per case over the files, where the image-mean test sets the spp, the median and
the largest ratio, and the share the t quantiles at the row's degrees of freedom take by themselves
((t_{1-a/2, dof} + t_{0.99, dof}) / (z_{1-a/2} + z_{0.99}))^2 (dof = B - 1, or the pooled spread's
where the pixels are independent): what is left is the final spread's scatter about its
expectation, the plan's margin and the spp's rounding.
"""
from __future__ import annotations

import json
import math
import statistics
import sys

from harness.stats.distributions import norm_isf
from harness.stats.power import t_isf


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
        # (the row's own degrees of freedom: B - 1, or hundreds where its spread is pooled over pixels)
        dof = r.get("dof") or r["batches"] - 1
        kt = t_isf(a / 2, dof) + t_isf(0.01, dof)
        out.append((r["case"], r["status"], r["batches"], r["spp"], n_used / n_star,
                    plans.get(r["case"], {}).get("set_by"), (kt / k) ** 2))
    return out


def by_case(paths) -> int:
    per: dict = {}
    for path in paths:
        for case, _, b, spp, q, by, tq in ratios(json.load(open(path))):
            if by in (None, "image-mean"):
                per.setdefault(case, []).append((q, tq, b))
    print(f"{'case':50s} {'runs':>4s} {'median':>7s} {'max':>7s} {'t part':>7s} {'batches':>9s}")
    for case, v in sorted(per.items(), key=lambda kv: -statistics.median(x[0] for x in kv[1])):
        qs = sorted(x[0] for x in v)
        bs = sorted(x[2] for x in v)
        print(f"{case:50s} {len(v):4d} {statistics.median(qs):6.2f}x {qs[-1]:6.2f}x {sum(x[1] for x in v) / len(v):6.2f}x "
              f"{bs[0]:4d}-{bs[-1]:<4d}")
    return 0


def main(argv) -> int:
    if argv and argv[0] == "--by-case":
        return by_case(argv[1:])
    pooled = []
    for path in argv:
        doc = json.load(open(path))
        rs = ratios(doc)
        print(f"{path}: {len(rs)} image-mean rows")
        for case, status, b, spp, q, by, _ in sorted(rs, key=lambda x: -x[4]):
            print(f"  {q:10.2f}x  {b:4d} x {spp:6d}  {status:12s} {case}" + (f"  (spp set by {by})" if by else ""))
        qs = sorted(q for *_, q, by, _ in rs if by in (None, "image-mean"))
        if qs:
            med = statistics.median(qs)
            print(f"  where the image-mean test binds ({len(qs)}): median {med:.2f}x, range {qs[0]:.2f}x to {qs[-1]:.2f}x")
        pooled += qs
    if len(argv) > 1 and pooled:
        pooled.sort()
        q = [statistics.median(pooled), pooled[int(0.9 * (len(pooled) - 1))]]
        print(f"all {len(argv)} files, where the image-mean test binds ({len(pooled)} rows): median {q[0]:.2f}x, "
              f"90th percentile {q[1]:.2f}x, {sum(x <= 1.3 for x in pooled)} of {len(pooled)} at most 1.3x, "
              f"range {pooled[0]:.2f}x to {pooled[-1]:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
