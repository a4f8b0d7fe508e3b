"""Whether two folders of furnace JSON (written by benchmarks/json_identity.sh) are identical,
leaving out the volatile fields: times, dates, run ids and the paths that hold them, the
machine, and what a timing decides (the bench's efficiency and time figures).

    python benchmarks/same_json.py BEFORE_DIR AFTER_DIR [--also-volatile OTHER_BEFORE_DIR]

Each file present in both is walked field by field; every difference outside the volatile
fields is printed with its path. ``--also-volatile`` names a second run of the BEFORE code:
fields that differ between the two BEFORE runs are volatile by measurement (a renderer planned
by its timing batch), and are reported separately rather than as a change. Exit 0 when nothing
else differs, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

VOLATILE_KEYS = {"seconds", "created", "run_id", "machine", "time", "render_seconds", "elapsed", "wall",
                 "seconds_per_sample", "overhead", "per_sample"}
"""Keys whose values are times, dates, ids or the machine."""
VOLATILE_PATTERNS = [
    re.compile(r"\.furnace|store-[a-z-]+/|diagnostics/[0-9a-f-]+"),      # paths holding run ids
    re.compile(r"batches rendered, \d+ reused"),
]
BENCH_TIMED = re.compile(r"efficiency|time_to|tau|seconds|per_s|rrmse_at_budget|ranking|cheapest|budget|rounds_done|"
                         r"spp_per_s|overhead|ladder|top_spp|spp$|curve|rank")
"""In a bench, what the timing decides (the ladder is sized by the pilot's time)."""


def walk(a, b, path, out, bench):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in VOLATILE_KEYS or (bench and BENCH_TIMED.search(k)):
                continue
            if k not in a or k not in b:
                out.append((f"{path}.{k}", a.get(k, "<absent>"), b.get(k, "<absent>")))
                continue
            walk(a[k], b[k], f"{path}.{k}", out, bench)
        return
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((f"{path}[len]", len(a), len(b)))
            return
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", out, bench)
        return
    if isinstance(a, str) and isinstance(b, str):
        if any(p.search(a) for p in VOLATILE_PATTERNS) and any(p.search(b) for p in VOLATILE_PATTERNS):
            return
    if a != b:
        out.append((path, a, b))


def differences(fa: Path, fb: Path) -> list:
    a, b = json.loads(fa.read_text()), json.loads(fb.read_text())
    out: list = []
    walk(a, b, fa.stem, out, bench=fa.stem.startswith("bench"))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--also-volatile", type=Path, default=None, metavar="OTHER_BEFORE",
                    help="a second run of the before code: what differs between the two is volatile")
    a = ap.parse_args(argv)
    files = sorted(p.name for p in a.before.glob("*.json") if (a.after / p.name).exists())
    missing = sorted(p.name for p in a.before.glob("*.json") if not (a.after / p.name).exists())
    changed = 0
    for name in files:
        diffs = differences(a.before / name, a.after / name)
        noisy = set()
        if a.also_volatile is not None and (a.also_volatile / name).exists():
            noisy = {p for p, _, _ in differences(a.before / name, a.also_volatile / name)}
        real = [d for d in diffs if d[0] not in noisy]
        print(f"{name}: {'identical' if not real else f'{len(real)} differences'}"
              + (f" (leaving out {len(noisy)} fields that differ between two runs of the same code)" if noisy else ""))
        for p, x, y in real[:40]:
            print(f"    {p}: {json.dumps(x)[:160]}  !=  {json.dumps(y)[:160]}")
        changed += bool(real)
    for name in missing:
        print(f"{name}: only in {a.before}")
        changed += 1
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
