"""docs/ci/furnace-check.sh, the CI step of docs/ci.md, run as CI runs it: a baseline from a correct
cmd: renderer, then the same renderer (nothing worse) and a biased one (worse, exit 1)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from furnace.cli import main

ROOT = Path(__file__).resolve().parents[2]
TOY = ROOT / "tests" / "fixtures" / "toy_renderers.py"
SCRIPT = ROOT / "docs" / "ci" / "furnace-check.sh"


def _spec(kind):
    """The toy renderer ``kind`` as a command whose template, and so whose batch seeds, are the
    same in every checkout (tests/fixtures/stable_command.py)."""
    sys.path.insert(0, str(TOY.parent))
    from stable_command import toy_command
    return toy_command(kind)


@pytest.mark.slow        # (a cmd: renderer starts a process per batch: about a minute)
@pytest.mark.skipif(not Path("/bin/bash").exists(), reason="the CI step is a bash script")
def test_the_ci_script_passes_the_same_renderer_and_fails_a_biased_one(tmp_path):
    store = tmp_path / "base-store"
    args = ["--scenes", "closed-furnace-0.5", "--scene-format", "json", "--independent-pixels", "--store", str(store),
            "--no-progress", "--target-bias", "0.007"]
    assert main(["validate", "--renderer", _spec("good"), *args]) == 0
    base = tmp_path / "furnace-baseline.json"
    assert main(["baseline", "save", "latest", "-o", str(base), "--store", str(store)]) == 0
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "FURNACE_BASELINE": str(base), "FURNACE_ARGS": "--scene-format json --independent-pixels --seed 1"}
    env.pop("GITHUB_STEP_SUMMARY", None)

    def check(kind, out):
        e = {**env, "FURNACE_RENDERER": _spec(kind), "FURNACE_OUT": str(tmp_path / out)}
        return subprocess.run(["bash", str(SCRIPT)], env=e, capture_output=True, text=True, timeout=600)
    same = check("good", "same")
    assert same.returncode in (0, 3), same.stdout + same.stderr
    md = (tmp_path / "same" / "summary.md").read_text()
    assert "worse" not in md.split("|---")[0] and "closed-furnace-0.5" in md
    assert (tmp_path / "same" / "report" / "index.html").exists() and (tmp_path / "same" / "compare.xml").exists()
    worse = check("biased", "worse")
    assert worse.returncode == 1, worse.stdout + worse.stderr
    assert "**worse**" in (tmp_path / "worse" / "summary.md").read_text()


def test_the_ci_script_without_a_baseline_says_how_to_make_one(tmp_path):
    env = {**os.environ, "FURNACE_RENDERER": _spec("good"), "FURNACE_BASELINE": str(tmp_path / "none.json")}
    r = subprocess.run(["bash", str(SCRIPT)], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "furnace baseline save" in r.stderr
