"""How often ``furnace compare`` says what is true, over many seeds: each scenario renders a base
and a new run with the command line (each seed its own store) and tallies the comparison's words
per case and per measure.

    (same, noisier, biased, slowed-unpaired: a baseline of reference:mis-power at seed s, target 0.007;
    then furnace validate --baseline of the new renderer at seed s + 1000, compared)
    same      reference:mis-power again                                     (expected: never worse)
    noisier   planted noisier (+10% per-sample variance, the same mean)      (worse in variance, not bias)
    biased    planted biased (+1%)                                          (worse in bias)
    slowed-unpaired  planted slowed (+20% time), time not compared          (not worse)
    slowed    compare --render correct slowed: interleaved, time paired     (worse in time)
    twins     compare --render correct twin: one renderer under two names, time paired (never worse)
    heuristic compare --render mis-balance mis-power on the open furnace (closed forms: power's
              variance 0.026 against balance's 0.049) and the three light-over-plane scenes

    python benchmarks/compare_rates.py [--seeds 20] [--scenarios same noisier ...] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = ["closed-furnace-0.5", "sphere-light-plane"]
LIGHTS = ["open-furnace-diffuse", "sphere-light-plane", "rect-lights-plane", "disk-light-plane"]
PLANTED = "python:planted:{}"


def furnace(*args, store, env):
    tail = (["--store", store] if store else []) + (["--no-progress"] if args[0] != "baseline" else [])
    r = subprocess.run([sys.executable, "-m", "furnace", *args, *tail], cwd=ROOT, capture_output=True, text=True,
                       env=env)
    if r.returncode not in (0, 1, 3):
        raise RuntimeError(f"furnace {' '.join(args)} exited {r.returncode}: {r.stderr.strip()[-500:]}")
    return r


def _cases(doc: dict) -> list:
    return [{"case": c["case"], "verdict": c["verdict"],
             "measures": {m["name"]: {"verdict": m["verdict"], "estimate": m["estimate"], "ci": m["ci"],
                                      "judged": m["judged"]} for m in c["measures"]}} for c in doc["cases"]]


def seed_runs(seed: int, scenarios) -> list:
    """One seed's comparisons. The CI flow for the first four: a baseline from a correct run at
    --target-bias 0.007 (so that the two-sample test of a new run can reach 1%), then ``furnace
    validate --baseline`` of the new renderer (which plans the new side for that test), compared."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests" / "fixtures"),
                                                        os.environ.get("PYTHONPATH", "")])}
    out = []
    with tempfile.TemporaryDirectory() as d:
        store = f"{d}/s"
        flow = [s for s in scenarios if s in NEW]
        if flow:
            furnace("validate", "--renderer", "reference:mis-power", "--scenes", *SCENES, "--seed", str(seed),
                    "--target-bias", "0.007", "--json", f"{d}/base.json", "--workers", "1", store=store, env=env)
            furnace("baseline", "save", f"{d}/base.json", "-o", f"{d}/baseline.json", store=None, env=env)
        for name in scenarios:
            cmp = f"{d}/{name}.json"
            if name in NEW:
                furnace("validate", "--renderer", NEW[name], "--scenes", *SCENES, "--seed", str(seed + 1000),
                        "--baseline", f"{d}/baseline.json", "--json", f"{d}/{name}-new.json", "--workers", "1",
                        store=store, env=env)
                furnace("compare", f"{d}/baseline.json", f"{d}/{name}-new.json", "--json", cmp, store=None, env=env)
            elif name in ("slowed", "twins"):
                furnace("compare", "--render", PLANTED.format("correct"),
                        PLANTED.format("slowed" if name == "slowed" else "twin"), "--scenes",
                        *SCENES, "--seed", str(seed), "--workers", "1", "--json", cmp, store=store, env=env)
            elif name == "heuristic":
                furnace("compare", "--render", "reference:mis-balance", "reference:mis-power", "--scenes", *LIGHTS,
                        "--seed", str(seed), "--workers", "1", "--json", cmp, store=store, env=env)
            doc = json.loads(Path(cmp).read_text())
            out.append({"scenario": name, "seed": seed, "time": doc["time"], "cases": _cases(doc),
                        "notes": doc.get("notes", [])})
    return out


NEW = {"same": "reference:mis-power", "noisier": PLANTED.format("noisier"), "biased": PLANTED.format("biased"),
       "slowed-unpaired": PLANTED.format("slowed")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--scenarios", nargs="+",
                    default=["same", "noisier", "biased", "slowed", "twins", "slowed-unpaired", "heuristic"])
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(a.jobs) as ex:        # (each job is its own furnace processes)
        out = [r for rs in ex.map(lambda k: seed_runs(k, a.scenarios), range(a.seeds)) for r in rs]
    print(f"{len(out)} comparisons over {a.seeds} seeds in {time.perf_counter() - t0:.0f} s")
    for s in a.scenarios:
        rs = [r for r in out if r["scenario"] == s]
        print(f"\n{s} ({len(rs)} seeds; time {rs[0]['time']}):")
        per = defaultdict(lambda: defaultdict(Counter))
        for r in rs:
            for c in r["cases"]:
                per[c["case"]]["case"][c["verdict"]] += 1
                for m, v in c["measures"].items():
                    per[c["case"]][m][v["verdict"] if v["judged"] else "not judged"] += 1
        for case, ms in per.items():
            line = ", ".join(f"{m}: " + " ".join(f"{w} {n}" for w, n in sorted(cnt.items())) for m, cnt in ms.items())
            print(f"  {case}: {line}")
            for m in ("variance", "efficiency", "bias", "time"):
                est = sorted(c["measures"][m]["estimate"] for r in rs for c in r["cases"]
                             if c["case"] == case and m in c["measures"] and c["measures"][m]["estimate"] is not None)
                if est:
                    print(f"      {m}: median estimate {est[len(est) // 2]:.4g} (range {est[0]:.4g} to {est[-1]:.4g})")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
