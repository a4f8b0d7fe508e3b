"""The suite end to end: verdicts, reports, resume, bad options, and the
test of the tests (false-positive rate across seeds, broken variants fail)."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from furnace.cli import main
from harness.stats.distributions import ks_test
from harness.store import RunStore
from harness.suite import Case, Settings, run_suite

SMALL = [Case("open-furnace-diffuse", "reference:mis-balance", ("unbiased", "pixels", "variance"), 8),
         Case("sphere-light-plane", "reference:light", ("unbiased", "pixels"), 8),
         Case("disk-light-plane", "reference:mis-power", ("unbiased",), 8)]


def _run(tmp_path, cases, seed=0, **kw):
    store = RunStore(tmp_path / f"store{seed}")
    run_id = store.create_run("test", {"seed": seed})
    return run_suite(cases, settings=Settings(alpha=0.01, seed=seed), store=store, run_id=run_id, workers=1, **kw)


def test_quick_suite_via_cli_passes_and_writes_reports(tmp_path, capsys):
    j, x = tmp_path / "v.json", tmp_path / "v.xml"
    rc = main(["suite", "--scenes", "open-furnace-diffuse", "mirror-furnace", "--store", str(tmp_path / "s"),
               "--no-progress", "--json", str(j), "--junit", str(x), "--workers", "2"])
    out = capsys.readouterr().out
    assert rc == 0, out
    d = json.loads(j.read_text())
    assert d["passed"] and d["counts"]["FAIL"] == 0 and d["counts"]["PASS"] > 10
    assert all({"statistic", "p_value", "alpha", "passed", "detectable_bias", "message"} <= set(r) for r in d["results"])
    assert "<testsuite" in x.read_text()
    assert "passed" in out


@pytest.mark.parametrize("fault,scene", [("no-rr-division", "open-furnace-diffuse"),
                                         ("mis-ignores-pick", "rect-lights-plane"),
                                         ("light-pdf-x2", "disk-light-plane"),
                                         ("cosine-as-uniform", "open-furnace-diffuse")])
def test_broken_variants_fail_the_suite(tmp_path, capsys, fault, scene):
    rc = main(["suite", "--scenes", scene, "--estimators", f"broken:{fault}", "--store", str(tmp_path),
               "--no-progress", "--workers", "1"])
    assert rc == 1, capsys.readouterr().out


def test_reference_renderer_and_estimator_options_are_honoured(tmp_path, capsys):
    j = tmp_path / "v.json"
    # --renderer reference:<variant>?<options> runs that estimator, not the default suite
    rc = main(["suite", "--renderer", "reference:light?kernel=fast", "--scenes", "mirror-furnace", "disk-light-plane",
               "--store", str(tmp_path), "--no-progress", "--workers", "1", "--json", str(j)])
    assert rc == 0, capsys.readouterr().out
    rows = json.loads(j.read_text())["results"]
    assert {r["case"] for r in rows} == {"mirror-furnace / light?kernel=fast", "disk-light-plane / light?kernel=fast"}
    mirror = [r for r in rows if r["case"].startswith("mirror")]
    assert mirror and all(r["status"] == "SKIP" and "kernel=fast cannot render" in r["message"] for r in mirror)
    # --estimators with options; a wrong fast estimator still fails
    rc = main(["suite", "--estimators", "light?dtype=float32&kernel=general", "broken:light-pdf-x2?kernel=fast",
               "--scenes", "disk-light-plane", "--store", str(tmp_path), "--no-progress", "--workers", "1",
               "--json", str(j)])
    assert rc == 1
    rows = json.loads(j.read_text())["results"]
    bad = {r["case"] for r in rows if r["status"] == "FAIL"}
    assert bad == {"disk-light-plane / broken:light-pdf-x2?kernel=fast"}, rows


def test_bad_options_are_one_line_exit_2(tmp_path, capsys):
    for argv in (["suite", "--alpha", "2"], ["suite", "--target-bias", "-1"], ["suite", "--scenes", "nope"],
                 ["suite", "--estimators", "mis-powr"], ["suite", "--estimators", "mis-power?kernel=gpu"],
                 ["suite", "--profile", "huge"],
                 ["suite", "--renderer", "warp:drive"], ["suite", "--tolerance", "nan"],
                 ["suite", "--resume", "no-such-run", "--store", str(tmp_path)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("furnace: error:") and "\n" not in err, (argv, err)


def test_runs_lists_stored_runs(tmp_path, capsys):
    _run(tmp_path, SMALL[:1])
    assert main(["runs", "--store", str(tmp_path / "store0"), "--json"]) == 0
    runs = json.loads(capsys.readouterr().out)
    assert len(runs) == 1 and runs[0]["batches"] > 0


class _Count:
    """A runner observer that counts the batches it sees rendered."""

    def __init__(self):
        self.rendered = 0

    def start(self, label, total):
        pass

    def advance(self, task):
        self.rendered += 1

    def close(self):
        pass


def test_resume_recomputes_nothing(tmp_path):
    store = RunStore(tmp_path)
    rid = store.create_run("test", {})
    first = _Count()
    v1 = run_suite(SMALL, settings=Settings(), store=store, run_id=rid, workers=1, observer=first)
    n1 = store.runs()[0]["batches"]
    assert first.rendered == n1 > 0                 # (the observer sees every rendered batch)
    again = _Count()
    v2 = run_suite(SMALL, settings=Settings(), store=store, run_id=rid, workers=1, observer=again)
    assert again.rendered == 0 and store.runs()[0]["batches"] == n1
    assert [r.check.p_value for r in v1.rows] == [r.check.p_value for r in v2.rows]


def test_interrupted_run_resumes_without_loss(tmp_path):
    env = dict(os.environ, FURNACE_HOME=str(tmp_path))
    cmd = [sys.executable, "-m", "furnace", "suite", "--scenes", "closed-furnace-0.9", "sphere-light-plane",
           "--no-progress", "--workers", "1"]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    store = RunStore(tmp_path)
    deadline = time.time() + 120
    while time.time() < deadline:                 # wait until some batches are stored
        runs = store.runs()
        if runs and runs[0]["batches"] >= 6:
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, (out, err)
    assert "--resume" in err and "Traceback" not in err
    before = store.runs()[0]["batches"]
    assert before >= 6
    r = subprocess.run(cmd + ["--resume"], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    runs = store.runs()
    assert len(runs) == 1 and runs[0]["batches"] >= before and runs[0]["status"] == "passed"


def test_same_seed_same_verdict(tmp_path):
    a = _run(tmp_path / "a", SMALL, seed=3)
    b = _run(tmp_path / "b", SMALL, seed=3)
    assert [r.check.statistic for r in a.rows] == [r.check.statistic for r in b.rows]


@pytest.mark.slow
def test_false_positive_rate_across_seeds_and_uniform_p_values(tmp_path):
    """The suite over correct variants, 40 seeds: family-wise false positives
    at most alpha (Holm is conservative), per-check p-values KS-uniform."""
    fails, ps = 0, []
    n_seeds = 40
    for seed in range(n_seeds):
        v = _run(tmp_path, SMALL, seed=1000 + seed)
        fails += not v.passed
        ps += [r.check.p_value for r in v.rows if r.check.name == "image-mean"]
    rate = fails / n_seeds
    print(f"\nsuite false-positive rate over {n_seeds} seeds: {rate:.3f} (alpha 0.01); {len(ps)} image-mean p-values")
    # binomial: P(X >= fails | p = 0.01) must not be tiny
    from harness.stats.distributions import betainc
    p_binom = float(betainc(fails, n_seeds - fails + 1, 0.01)[0]) if fails else 1.0
    assert p_binom > 1e-3, rate
    assert ks_test(ps)[1] > 1e-3
