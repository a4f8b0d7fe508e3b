"""Held-out planted edge faults (``estimators.config.EDGE_FAULTS``): a renderer whose only defect
is at a numerical edge is caught by the stress family aimed at that edge and by no other; the
same estimator without the fault (same general loop) passes the families that catch the faults
(each other family is passed by the faulty runs of that estimator, which sweep every family: what
"by no other" asserts). Each fault acts on something the catalogue's well-conditioned scenes
never reach:

- ``absolute-ray-offset``: a fixed 1e-4 ray epsilon -- caught by ``scaled`` (at 1e-4 the whole
  scene is 4e-4 wide);
- ``cone-pdf-float32``: the sphere light's solid angle in float32 -- caught by
  ``sphere-light-shrink`` (from r = 1e-3, black below 1e-4);
- ``pick-past-end``: u above the pick table's last running sum (which rounds below 1) reads
  past the table -- caught by ``random-ends-lights`` at u = 1 - 2^-53 (non-finite samples).
"""
import json

import pytest

from furnace.cli import main
from harness.stress import families as stress_families

pytestmark = pytest.mark.slow

CASES = [   # (spec, the families that must fail, the families swept: None for every one)
    ("mis-power?fault=absolute-ray-offset", {"scaled"}, None),
    ("mis-power-solid-angle?fault=cone-pdf-float32", {"sphere-light-shrink"}, None),
    ("mis-power?fault=pick-past-end", {"random-ends-lights"}, None),
    ("mis-power?kernel=general", set(), ["scaled", "random-ends-lights"]),
    ("mis-power-solid-angle?kernel=general", set(), ["sphere-light-shrink"]),
]


def _failing_families(tmp_path, spec, families=None):
    j = tmp_path / "stress.json"
    rc = main(["stress", "--renderer", f"reference:{spec}", "--store", str(tmp_path / "s"), "--no-progress",
               "--json", str(j), *(["--families", *families] if families else [])])
    d = json.loads(j.read_text())
    fams = {f["family"] for f in d["stress"] if any(m["status"] == "FAIL" for m in f["members"])}
    return rc, fams, d


@pytest.mark.parametrize("spec,expected,families", CASES, ids=[c[0] for c in CASES])
def test_an_edge_fault_is_caught_by_its_family_alone(tmp_path, spec, expected, families):
    rc, fams, d = _failing_families(tmp_path, spec, families)
    swept = families or [f.name for f in stress_families()]
    assert sorted(f["family"] for f in d["stress"]) == sorted(swept)
    assert fams == expected, (spec, fams)
    assert rc == (1 if expected else rc)
    if "pick-past-end" in spec:
        # caught as non-finite samples, with the pixel and seed of the first
        f = next(f for f in d["stress"] if f["family"] == "random-ends-lights")
        bad = [m for m in f["members"] if m["status"] == "FAIL"]
        assert [m["value"] for m in bad] == [53]
        assert bad[0]["nonfinite"] > 0 and {"seed", "row", "col", "sample"} <= set(bad[0]["first"]["nonfinite"])
