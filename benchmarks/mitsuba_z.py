"""Mitsuba's image-mean z in `furnace validate` runs, read with the batches the runs stored: per
scene, the variance of the rows' z over the runs, the spread of the batch image means within a run
over the sum of their pixels' spreads (1 where pixels are independent: what the pooled test
assumes), and the lag-1 correlation of consecutive batch image means within a run (about -1/B for
independent batches). Prints a line per scene; asserts nothing.

    python benchmarks/mitsuba_z.py OUT FIRST N [--analyse-only]

Runs `furnace validate --renderer mitsuba --mitsuba-variant llvm_ad_rgb` on open-furnace-diffuse,
sphere-light-plane and rect-lights-plane for seeds FIRST .. FIRST + N - 1, each with its own store
under OUT (a seed whose JSON is there already is not run again).
"""
from __future__ import annotations

import argparse
import json
import os
import sqlite3
import subprocess
import sys

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
SCENES = ["open-furnace-diffuse", "sphere-light-plane", "rect-lights-plane"]


def run(out: str, seed: int) -> None:
    if os.path.exists(f"{out}/v{seed}.json"):
        return
    subprocess.run([sys.executable, "-m", "furnace", "validate", "--renderer", "mitsuba", "--mitsuba-variant",
                    "llvm_ad_rgb", "--scenes", *SCENES, "--seed", str(seed), "--no-progress", "--workers", "1",
                    "--store", f"{out}/s{seed}", "--json", f"{out}/v{seed}.json"], cwd=ROOT, capture_output=True,
                   env=dict(os.environ, PYTHONPATH=ROOT))


def rows(out: str, seed: int):
    """(scene, z, main batch means (B, H, W, 3)) of each image-mean row of one run; a row's batches
    are the case's whose main batch count and spp are the row's."""
    v = json.load(open(f"{out}/v{seed}.json"))
    db = sqlite3.connect(f"{out}/s{seed}/index.sqlite")
    q = db.execute("SELECT case_id, idx, path, spp FROM batches WHERE purpose='main' ORDER BY idx").fetchall()
    db.close()
    for r in v["results"]:
        if r["name"] != "image-mean" or r["status"] == "SKIP":
            continue
        ids = [c for c in sorted({x[0] for x in q})
               if sum(x[0] == c for x in q) == r["batches"] and all(x[3] == r["spp"] for x in q if x[0] == c)]
        if len(ids) == 1:
            m = np.array([np.load(f"{out}/s{seed}/batches/{p}")["mean"] for c, _, p, _ in q if c == ids[0]])
            yield r["case"].split(" / ")[0], float(r["statistic"]), m


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out")
    ap.add_argument("first", type=int)
    ap.add_argument("n", type=int)
    ap.add_argument("--analyse-only", action="store_true")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    seeds = range(a.first, a.first + a.n)
    if not a.analyse_only:
        for s in seeds:
            run(a.out, s)
    per: dict = {}
    w = np.array([0.2126, 0.7152, 0.0722])      # (any fixed channel weights: the ratio is 1 for independent pixels)
    for s in seeds:
        for scene, z, m in rows(a.out, s):
            y = (m @ w).reshape(m.shape[0], -1)              # (B, P): each pixel's share of the image mean
            img = y.sum(1)
            per.setdefault(scene, []).append((z, img.var(ddof=1) / y.var(0, ddof=1).sum(),
                                              np.corrcoef(img[:-1], img[1:])[0, 1], m.shape[0]))
    for scene, v in per.items():
        x = np.array(v)
        se = x.std(0, ddof=1) / np.sqrt(len(x))
        print(f"{scene:22s} rows {len(x)}  z variance {x[:, 0].var(ddof=1):.3f}  z mean {x[:, 0].mean():+.3f}  "
              f"image-mean spread / pooled {x[:, 1].mean():.3f} +- {se[1]:.3f}  lag-1 correlation "
              f"{x[:, 2].mean():+.3f} +- {se[2]:.3f}  batches {np.median(x[:, 3]):.0f}")
    z = np.array([t[0] for v in per.values() for t in v])
    print(f"all: z variance {z.var(ddof=1):.3f} over {len(z)} rows, |z| > 2.58 in {int((abs(z) > 2.58).sum())}")


if __name__ == "__main__":
    main()
