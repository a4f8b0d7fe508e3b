"""The allocator setting (:mod:`estimators.memory`) changes where arrays live, not what is computed."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# scenes of both kernels (the fast one: closed furnace, the lights over a plane; the general
# loop: the dielectric, the mixture, a point light), both dtypes, several estimators; 64 x 64 x 8
# spp, so that a pool row (2^15 paths) and the sums are above glibc's default mmap threshold
CASES = [(s, v, dt) for s in ("closed-furnace-0.5", "sphere-light-plane", "rect-lights-plane", "disk-light-plane")
         for v in ("mis-power", "uniform", "light-power-pick") for dt in ("float32", "float64")]
CASES += [(s, "mis-balance", dt) for s in ("dielectric-furnace", "mixture-furnace", "point-light-sphere")
          for dt in ("float32", "float64")]

_RENDER = """
import sys, numpy as np
sys.path.insert(0, {root!r})
import analytic_scenes as A
from estimators import get_variant
from estimators.memory import keep_freed_memory
from estimators.render import render_sums
state = keep_freed_memory()        # "raised", or "system" under FURNACE_MALLOC=system
out = {{}}
for k, (s, v, dt) in enumerate({cases!r}):
    cfg = get_variant(v).replace(dtype=dt)
    s1, s2, s3, audit, truncated, kernel = render_sums(A.get(s).scene(64, 64), cfg, 8, 100 + k)
    out[f"{{k}}"] = np.stack([s1, s2, s3])
    out[f"{{k}}_meta"] = np.array([truncated, audit.nonfinite, kernel == "fast"])
out["state"] = np.array([state])
np.savez(sys.argv[1], **out)
"""


def _render(tmp_path, name, env):
    path = tmp_path / f"{name}.npz"
    code = _RENDER.format(root=ROOT, cases=CASES)
    run = subprocess.run([sys.executable, "-c", code, str(path)], env={**os.environ, **env},
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    return np.load(path)


def test_renders_are_bit_identical_with_the_allocator_raised_and_left_alone(tmp_path):
    raised = _render(tmp_path, "raised", {"FURNACE_MALLOC": ""})
    system = _render(tmp_path, "system", {"FURNACE_MALLOC": "system"})
    if raised["state"][0] == "unavailable":
        pytest.skip("not glibc: the allocator setting does nothing here")
    assert raised["state"][0] == "raised" and system["state"][0] == "system"
    fast = sum(bool(raised[f"{k}_meta"][2]) for k in range(len(CASES)))
    assert 0 < fast < len(CASES)                     # both kernels are in the comparison
    for k, case in enumerate(CASES):
        a, b = raised[str(k)], system[str(k)]
        assert np.isfinite(a).all() and a[0].sum() > 0, case
        assert a.tobytes() == b.tobytes(), f"{case}: the renders differ where the allocator differs"
        assert (raised[f"{k}_meta"] == system[f"{k}_meta"]).all(), case


_WHO = """
import sys; sys.path.insert(0, {root!r})
import estimators.memory as m
{call}
print(m._state)
"""


@pytest.mark.parametrize("call, want", [
    ("from furnace.cli import main; main(['scenes'])", "raised"),                         # the command
    ("from harness.runner import default_signals; default_signals()", "raised"),         # its workers
    ("import analytic_scenes as A; from estimators import get_variant; from estimators.render import render_sums; "
     "render_sums(A.get('sphere-light-plane').scene(8, 8), get_variant('mis-power'), 2, 0)", "None"),   # a library user
])
def test_furnaces_own_processes_raise_the_thresholds_and_a_program_using_the_tracer_does_not(call, want):
    run = subprocess.run([sys.executable, "-c", _WHO.format(root=ROOT, call=call)], env={**os.environ, "FURNACE_MALLOC": ""},
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    got = run.stdout.split()[-1]
    if got == "unavailable":
        pytest.skip("not glibc")
    assert got == want


def test_the_setting_is_applied_once_and_can_be_declined():
    code = ("import sys; sys.path.insert(0, %r)\n"
            "from estimators.memory import keep_freed_memory\n"
            "print(keep_freed_memory(), keep_freed_memory())" % ROOT)
    for env, want in (("", "raised"), ("system", "system"), (" System ", "system")):
        run = subprocess.run([sys.executable, "-c", code], env={**os.environ, "FURNACE_MALLOC": env},
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        got = run.stdout.split()
        if env == "" and got[0] == "unavailable":
            pytest.skip("not glibc")
        assert got == [want, want]
