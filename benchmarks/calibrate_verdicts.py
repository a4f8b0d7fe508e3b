"""Do the verdicts keep their promise? Over many seeds, per renderer configuration: how often a
planted bias equal to the target is caught (the case FAILs), how often a correct renderer fails
(the family-wise false-positive rate), and how often a case is INCONCLUSIVE -- a PASS with a
bias at the target would be the broken promise. Prints a table; asserts nothing.

    python benchmarks/calibrate_verdicts.py [--seeds 20] [--configs ours,cmd,mitsuba,heavy] [--workers 2]

Each run is ``furnace validate`` (quick profile) of one renderer on three scenes, with
``--planted-gain 1 + target`` or 1.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
SCENES = ["open-furnace-diffuse", "sphere-light-plane", "rect-lights-plane"]
CONFIGS = {
    "ours": (["--renderer", "reference:mis-power"], SCENES),
    "cmd": (["--renderer", f"cmd:{sys.executable} {ROOT}/benchmarks/exr_renderer.py {{scene}} {{spp}} {{seed}} {{output}}",
             "--scene-format", "json"], SCENES),
    # the same command declaring what it does: each sample lands in its own pixel (planned from
    # each pixel's spread, as Mitsuba is, and judged by the per-pixel tests too)
    "cmd-independent": (["--renderer", f"cmd:{sys.executable} {ROOT}/benchmarks/exr_renderer.py {{scene}} {{spp}} "
                         "{seed} {output}", "--scene-format", "json", "--independent-pixels"], SCENES),
    "cmd-one-scene": (["--renderer", f"cmd:{sys.executable} {ROOT}/benchmarks/exr_renderer.py {{scene}} {{spp}} {{seed}} "
                       "{output}", "--scene-format", "json"], ["sphere-light-plane"]),
    "mitsuba": (["--renderer", "mitsuba", "--mitsuba-variant", "llvm_ad_rgb"], SCENES),
    # Mitsuba with its default pixel filter (gaussian, stddev 0.5): each sample spreads over several
    # pixels, so they are not independent; planned and tested on its image means (Stein's design)
    "mitsuba-gaussian": (["--renderer", "mitsuba", "--mitsuba-variant", "llvm_ad_rgb", "--pixel-filter", "gaussian:0.5"],
                         SCENES),
    # Mitsuba against our tracer: both sides pooled over their pixels, the comparisons' round and
    # test on both sides' planned batches
    "mitsuba-against": (["--renderer", "mitsuba", "--mitsuba-variant", "llvm_ad_rgb", "--against", "reference"],
                        SCENES),
    # our tracer as a Python function returning images only, its pixels not declared independent:
    # planned from its pilot's image means alone, in-process (no start-up per batch)
    "python": (["--renderer", "python:tests.fixtures.planted:correct"], SCENES),
    # the same function declaring its pixels independent (as ``cmd-independent``, without the EXR and the
    # process a batch): planned from each pixel's spread, judged by the per-pixel tests too
    "python-independent": (["--renderer", "python:tests.fixtures.planted:correct", "--independent-pixels"], SCENES),
    # the same, with two-sample comparisons against our tracer (each a case of its own below: its
    # sides' spreads from their planned batches, the Behrens-Fisher distribution)
    "python-against": (["--renderer", "python:tests.fixtures.planted:correct", "--against", "reference"], SCENES),
    "heavy": (["--renderer", "python:benchmarks.heavy_tails:random_factor"], SCENES),
    "heavy-few-paths": (["--renderer", "python:benchmarks.heavy_tails:few_light_paths"], SCENES),
}


def run(config, gain, seed, target, keep=None):
    args, scenes = CONFIGS[config]
    with tempfile.TemporaryDirectory() as d:
        j = os.path.join(d, "v.json")
        cmd = [sys.executable, "-m", "furnace", "validate", *args, "--scenes", *scenes, "--seed", str(seed),
               "--target-bias", str(target), "--no-progress", "--workers", "1", "--store", os.path.join(d, "s"),
               "--json", j]
        if gain != 1.0:
            cmd += ["--planted-gain", repr(gain)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=ROOT))
        dt = time.perf_counter() - t0
        if not os.path.exists(j):
            return {"error": (p.stderr.strip().splitlines() or ["?"])[-1], "seconds": dt}
        v = json.load(open(j))
        if keep:                        # (for benchmarks/cost_ratio.py: samples per verdict)
            shutil.copy(j, os.path.join(keep, f"{config}-{gain:g}-{seed}.json"))
    # a case's verdict: FAIL if any of its rows failed (a case stops at the look where one does),
    # else INCONCLUSIVE if any was, else PASS
    cases: dict = {}
    for r in v["results"]:
        if r["status"] != "SKIP":         # (a two-sample comparison is a case of its own)
            key = r["case"].split(" / ")[0] + (" vs" if "  vs  " in r["case"] else "")
            cases.setdefault(key, set()).add(r["status"])
    verdict = {c: "FAIL" if "FAIL" in st else "INCONCLUSIVE" if "INCONCLUSIVE" in st else "PASS"
               for c, st in cases.items()}
    return {"rc": p.returncode, "seconds": dt, "fail_any": v["counts"]["FAIL"] > 0,
            "rows": sorted(verdict.items()), "notes": v["notes"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--configs", default="ours,cmd,mitsuba,heavy")
    ap.add_argument("--target", type=float, default=0.01)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--gains", default=None, help="planted gains, comma-separated (default: 1 and 1 + target)")
    ap.add_argument("--json", default=None, help="write every run's outcome")
    ap.add_argument("--keep", default=None, help="a folder to keep every run's verdict JSON in (CONFIG-GAIN-SEED.json)")
    a = ap.parse_args()
    if a.keep:
        os.makedirs(a.keep, exist_ok=True)        # (a folder named but not there: made, not a crash at the first copy)
    out = {}
    print(f"quick profile, scenes {', '.join(SCENES)} (cmd-one-scene: the second), target {a.target:g}, seeds "
          f"{a.first_seed}..{a.first_seed + a.seeds - 1}")
    print(f"{'config':16s} {'gain':>6s} {'cases':>16s} {'FAIL':>6s} {'INCONCL':>8s} {'PASS':>6s} "
          f"{'runs w/ any FAIL':>17s} {'s/run':>6s}")
    for config in a.configs.split(","):
        gains = [1.0] if config.startswith("heavy") else [1.0, 1.0 + a.target]
        if a.gains:
            gains = [float(g) for g in a.gains.split(",")]
        for gain in gains:
            seeds = range(a.first_seed, a.first_seed + a.seeds)
            with ThreadPoolExecutor(a.workers) as ex:
                res = list(ex.map(lambda s: run(config, gain, s, a.target, a.keep), seeds))
            out[f"{config}@{gain}"] = res
            errs = [r for r in res if "error" in r]
            ok = [r for r in res if "error" not in r]
            rows = [st for r in ok for _, st in r["rows"]]
            n = len(rows)
            c = {k: rows.count(k) for k in ("FAIL", "INCONCLUSIVE", "PASS")}
            anyf = sum(r["fail_any"] for r in ok)
            sec = sum(r["seconds"] for r in res) / max(len(res), 1)
            print(f"{config:16s} {gain:6.3f} {n:16d} {c['FAIL']:6d} {c['INCONCLUSIVE']:8d} {c['PASS']:6d} "
                  f"{anyf:>8d} of {len(ok):<5d} {sec:6.1f}" + (f"  ({len(errs)} errors: {errs[0]['error']})" if errs else ""),
                  flush=True)
    if a.json:
        json.dump(out, open(a.json, "w"), indent=1)


if __name__ == "__main__":
    main()
