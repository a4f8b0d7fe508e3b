"""Faults a new user meets, each with the test that failed before its fix: damaged store files,
SIGTERM, a cmd: wrapper's orphans, NaN images, bad arguments found only after a run, a run that
verified nothing, NaN in JSON."""
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from furnace.cli import main
from harness.store import RunStore

FIX = Path(__file__).parents[1] / "fixtures"
sys.path.insert(0, str(FIX))
ROOT = Path(__file__).parents[2]


def _alive_with(marker: str) -> list:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if marker in (d / "cmdline").read_bytes().decode(errors="replace"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


def test_damaged_batch_files_are_recomputed_on_resume(tmp_path, capsys):
    s = str(tmp_path / "s")
    argv = ["suite", "--scenes", "closed-furnace-0.5", "--estimators", "brdf-rr-albedo", "--store", s,
            "--no-progress", "--json", str(tmp_path / "a.json")]
    assert main(argv) == 0
    files = sorted((tmp_path / "s" / "batches").rglob("*.npz"))
    files[0].write_bytes(b"")                                    # empty: EOFError
    files[1].write_bytes(files[1].read_bytes()[:50])             # truncated: BadZipFile
    files[2].write_bytes(b"PK\x03\x04 garbage")
    capsys.readouterr()
    assert main(argv[:-1] + [str(tmp_path / "b.json"), "--resume"]) == 0
    out = capsys.readouterr().out
    assert "3 batches rendered" in out                           # the three damaged ones, again
    a, b = (json.loads((tmp_path / f).read_text())["results"] for f in ("a.json", "b.json"))
    assert [r["p_value"] for r in a] == [r["p_value"] for r in b]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_during_a_batch_commit_is_delivered_after_it(tmp_path, monkeypatch, signum):
    """Ctrl-C landing inside ``np.savez`` once became a ``ValueError`` traceback (rc 1, CI run of
    410c648) and the batch was lost: the commit is now whole, the interrupt comes right after it."""
    import numpy as np

    from harness.batch import Batch
    from harness.errors import Terminated
    from harness.lifecycle import sigterm_as_interrupt
    real_savez = np.savez

    def savez_interrupted(f, **arrays):
        f.write(b"PK")                               # part of the file written, then the signal
        signal.raise_signal(signum)
        f.seek(0)
        real_savez(f, **arrays)

    monkeypatch.setattr(np, "savez", savez_interrupted)
    with sigterm_as_interrupt():                       # (as the command line runs)
        store = RunStore(tmp_path)
        run = store.create_run("suite", {})
        b = Batch(mean=np.full((2, 2, 3), 0.5), spp=4, seed=7, second_moment=np.ones((2, 2, 3)))
        with pytest.raises(Terminated if signum == signal.SIGTERM else KeyboardInterrupt):
            store.put(run, "c", "main", 0, b)
    got = store.get(run, "c", "main", 0)
    assert got is not None and np.array_equal(got.mean, b.mean) and got.spp == 4


def test_sigterm_ends_a_run_like_ctrl_c(tmp_path):
    store = tmp_path / f"store-{uuid.uuid4().hex[:8]}"
    p = subprocess.Popen([sys.executable, "-m", "furnace", "suite", "--scenes", "closed-furnace-0.9",
                          "--estimators", "mis-power", "light", "brdf", "--profile", "full", "--store", str(store),
                          "--no-progress", "--workers", "2"], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        # until a batch is stored and the pool's workers are up (between the pilot's pool and the
        # main batches' one there is a moment with none)
        t0 = time.time()
        stored = False
        while time.time() - t0 < 120 and p.poll() is None:
            try:
                with sqlite3.connect(store / "index.sqlite") as db:
                    stored = stored or db.execute("SELECT COUNT(*) FROM batches").fetchone()[0] > 0
            except sqlite3.Error:
                pass
            if stored and len(_alive_with(str(store))) >= 3:       # the CLI and its two workers
                break
            time.sleep(0.05)
        assert len(_alive_with(str(store))) >= 3
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
        p.communicate()
    assert p.returncode == 143, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "terminated" in lines[0] and "--resume" in lines[0], err
    time.sleep(0.5)
    assert _alive_with(str(store)) == []                         # no worker left behind
    assert RunStore(store).runs()[0]["status"] == "interrupted"


def test_an_interrupt_between_two_finished_batches_kills_the_batches_still_rendering(tmp_path):
    """An interrupt that lands while the runner stores a finished batch, not while it waits on
    the pool: the batches still rendering are killed at once, not waited for by the pool's close
    (here 30 s each), and the finished one is stored."""
    import analytic_scenes as A
    from harness.renderers.spec import RendererSpec
    from harness.runner import Runner, Task
    store = RunStore(tmp_path)
    rid = store.create_run("test", {})
    spec = RendererSpec.parse("python:toy_renderers:slow_unless_one_spp")
    scene = A.get("open-furnace-diffuse").scene(8, 8)
    workers = []

    class StopAfterTheFirst:
        def start(self, label, total):
            pass

        def advance(self, task):
            workers.extend(runner.executor._ex._processes.values())
            raise KeyboardInterrupt            # (as a signal delivered after the batch's commit)

        def close(self):
            pass

    runner = Runner(store, rid, workers=2, observer=StopAfterTheFirst())     # (its own LocalPool)
    tasks = [Task("c", "main", i, spec, scene, 1 if i == 0 else 2, i) for i in range(4)]
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        try:
            runner.run(tasks)
        finally:
            runner.close()                      # (as run_suite does on its way out)
    assert time.perf_counter() - t0 < 10
    assert workers and not any(p.is_alive() for p in workers)
    assert store.get(rid, "c", "main", 0) is not None      # the finished batch is stored


def _send_half_a_result(sent: str):
    """In a pool's worker: the start of a result message (its header promises 1 MB, 10 bytes
    follow), as a worker killed while it sends its result leaves it; then wait to be killed."""
    import struct
    frame = sys._getframe()
    while "result_queue" not in frame.f_locals:          # concurrent.futures' _process_worker
        frame = frame.f_back
    os.write(frame.f_locals["result_queue"]._writer.fileno(),          # its end of the result pipe
             struct.pack("!i", 1 << 20) + b"0123456789")
    Path(sent).touch()
    time.sleep(120)


def test_a_pool_killed_while_a_worker_sends_its_result_lets_the_process_exit(tmp_path):
    """The CI run of afb2442: SIGTERM killed the pool's workers while one sent its batch (a
    batch's message is more than the 16 KiB multiprocessing writes at once: several writes). The pool's manager thread
    then waited forever for the rest of the message, and the interpreter's exit waited for it:
    the run hung 60 s after printing "terminated". ``kill_pool`` must leave no thread waiting."""
    from concurrent.futures import ProcessPoolExecutor

    from harness.runner import default_signals, kill_pool
    ex = ProcessPoolExecutor(1, initializer=default_signals)
    ex.submit(_send_half_a_result, str(tmp_path / "sent"))
    manager = ex._executor_manager_thread
    deadline = time.time() + 30
    while not (tmp_path / "sent").exists() and time.time() < deadline:
        time.sleep(0.01)                                # until the half message is in the pipe
    time.sleep(0.2)                                     # (and the manager reads into it)
    assert (tmp_path / "sent").exists()
    t0 = time.perf_counter()
    kill_pool(ex)
    manager.join(timeout=10)
    assert not manager.is_alive(), "the pool's manager thread still waits for the rest of a result"
    assert time.perf_counter() - t0 < 10


def test_a_timed_out_command_takes_what_it_started_with_it(tmp_path, capsys):
    marker = f"furnace-orphan-{uuid.uuid4().hex}"
    spec = f"cmd:{sys.executable} {FIX / 'wrapper_sleeper.py'} {marker} {{output}}"
    rc = main(["validate", "--renderer", spec, "--scenes", "mirror-furnace", "--timeout", "1", "--store",
               str(tmp_path / "s"), "--no-progress", "--scene-format", "json"])
    assert rc == 1
    assert "timed out after 1 s" in capsys.readouterr().out
    time.sleep(0.5)
    assert _alive_with(marker) == []


def test_a_nan_image_is_never_a_pass(tmp_path):
    j = tmp_path / "v.json"
    rc = main(["validate", "--renderer", "python:toy_renderers:all_nan", "--scenes", "open-furnace-diffuse",
               "--store", str(tmp_path / "s"), "--no-progress", "--json", str(j)])
    assert rc == 1
    rows = json.loads(j.read_text())["results"]
    assert not [r for r in rows if r["status"] == "PASS"], [(r["name"], r["status"]) for r in rows]
    fin = next(r for r in rows if r["name"] == "finite")
    assert "pixel values" in fin["message"] and "samples" not in fin["message"]
    # NaN is null in JSON, and the row says which field was what
    json.loads(j.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))   # strict JSON
    for r in rows:
        for k in ("statistic", "p_value", "bias", "adjusted_p", "detectable_bias", "se"):
            assert r.get(k) is None or isinstance(r[k], (int, float)), (r["name"], k, r.get(k))
    im = next(r for r in rows if r["name"] == "image-mean")
    assert im["statistic"] is None and im["nonfinite"]["statistic"] == "nan"


@pytest.mark.parametrize("argv,msg", [
    (["suite", "--seed", "-5"], "seed must be an integer >= 0"),
    (["suite", "--json", "/nonexistent/x.json"], "folder /nonexistent does not exist"),
    (["suite", "--junit", "/nonexistent/x.xml"], "folder /nonexistent does not exist"),
    (["validate", "--renderer", "reference:brdf", "--json", "/nonexistent/x.json"], "does not exist"),
    (["bench", "--json", "/nonexistent/x.json"], "does not exist"),
    (["bench", "--seed", "-1"], "seed must be an integer >= 0"),
])
def test_bad_arguments_are_refused_before_a_run_starts(tmp_path, capsys, argv, msg):
    s = tmp_path / "s"
    assert main(argv + ["--store", str(s), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0], err
    assert not s.exists() or RunStore(s).runs() == []            # no empty 'running' run left


def test_a_run_that_verified_nothing_says_so_and_does_not_exit_0(tmp_path, capsys):
    rc = main(["suite", "--scenes", "point-light-sphere", "--estimators", "brdf", "--store", str(tmp_path / "s"),
               "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 3
    assert "nothing was verified" in out


def test_reproducibility_is_probed_and_recorded_with_the_run(tmp_path, capsys):
    """Another renderer's reproducibility is measured, not assumed: a renderer that draws from
    the clock is found out, and the stored result says so."""
    s = tmp_path / "s"
    rc = main(["validate", "--renderer", "python:toy_renderers:unseeded", "--scenes", "open-furnace-diffuse",
               "--store", str(s), "--no-progress"])
    out = capsys.readouterr().out
    assert rc in (0, 1, 3)
    assert "NOT bit-for-bit reproducible for a seed" in out
    res = RunStore(s).load_result(RunStore(s).runs()[0]["run_id"])
    assert res["reproducibility"]["bit_identical"] is False and res["reproducibility"]["pixels_differing"] > 0
    assert main(["validate", "--renderer", "python:toy_renderers:good", "--scenes", "open-furnace-diffuse",
                 "--store", str(s), "--no-progress"]) == 0
    assert "agreed bit for bit" in capsys.readouterr().out


def test_the_reproducibility_probe_renders_one_of_the_runs_own_batches_again(tmp_path):
    """The probe re-renders the first case's first main batch (its spp, its seed) with fresh
    adapters and compares each image with the stored one, bit for bit: one changed pixel of the
    stored batch is found, and the probe costs two batches at the run's spp, not 256 spp."""
    import numpy as np

    import analytic_scenes as A
    from harness.renderers.spec import RendererSpec
    from harness.runner import case_key, probe_reproducibility
    j = tmp_path / "v.json"
    assert main(["validate", "--renderer", "python:toy_renderers:good", "--scenes", "open-furnace-diffuse",
                 "--store", str(tmp_path / "s"), "--no-progress", "--json", str(j)]) == 0
    (plan,) = json.loads(j.read_text())["plans"].values()
    store = RunStore(tmp_path / "s")
    run_id = store.runs()[0]["run_id"]
    repro = store.load_result(run_id)["reproducibility"]
    assert repro["bit_identical"] and repro["renders"] == 3 and repro["spp"] == plan["spp"] < 256
    spec = RendererSpec.parse("python:toy_renderers:good")
    key = case_key("open-furnace-diffuse", spec.text, 12)
    first = store.get(run_id, key, "main", 0)            # the run's own first main batch
    assert (first.spp, first.seed) == (repro["spp"], repro["seed"])
    scene = A.get("open-furnace-diffuse").scene(12, 12)
    img = first.mean.copy()
    assert probe_reproducibility(spec, scene, first.spp, first.seed, img)["bit_identical"]
    img[3, 4, 1] = np.nextafter(img[3, 4, 1], np.inf)
    out = probe_reproducibility(spec, scene, first.spp, first.seed, img)
    assert not out["bit_identical"] and out["pixels_differing"] == 1


def test_an_interrupt_while_the_probe_renders_leaves_the_run_resumable(tmp_path, monkeypatch, capsys):
    """The probe renders after the run's batches: Ctrl-C there marks the run interrupted (its
    batches kept), and --resume finishes it from them without rendering a batch again."""
    import harness.runner as R
    real = R.probe_reproducibility

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(R, "probe_reproducibility", interrupted)
    s = tmp_path / "s"
    argv = ["validate", "--renderer", "python:toy_renderers:good", "--scenes", "open-furnace-diffuse",
            "--store", str(s), "--no-progress"]
    assert main(argv) == 130
    run = RunStore(s).runs()[0]
    assert run["status"] == "interrupted" and "--resume" in capsys.readouterr().err
    monkeypatch.setattr(R, "probe_reproducibility", real)
    assert main(argv + ["--resume", run["run_id"]]) == 0
    out = capsys.readouterr().out
    assert "0 batches rendered" in out and "agreed bit for bit" in out
    assert RunStore(s).load_result(run["run_id"])["reproducibility"]["bit_identical"]


def test_a_probe_that_fails_is_a_note_and_the_run_keeps_its_result(tmp_path, monkeypatch):
    """A renderer whose fresh instance breaks in the probe (after every batch of the run is
    rendered) loses nothing: the run finishes with its verdict, the note says the probe failed."""
    import harness.runner as R

    def breaks(*a, **k):
        raise RuntimeError("the license server is gone")
    monkeypatch.setattr(R, "probe_reproducibility", breaks)
    s, j = tmp_path / "s", tmp_path / "v.json"
    assert main(["validate", "--renderer", "python:toy_renderers:good", "--scenes", "open-furnace-diffuse",
                 "--store", str(s), "--no-progress", "--json", str(j)]) == 0
    assert any("reproducibility probe failed" in n and "license server" in n for n in json.loads(j.read_text())["notes"])
    run = RunStore(s).runs()[0]
    assert run["status"] == "passed" and RunStore(s).load_result(run["run_id"])["reproducibility"] is None


def test_a_black_renderer_fails_though_an_all_zero_image_alone_is_inconclusive(tmp_path):
    """All-zero batches cannot tell a broken renderer from an estimator whose contributions are
    rarer than its samples, so image-mean is INCONCLUSIVE; but the same black image for every
    seed is a FAIL of the seed check: the black renderer fails, a correct rare-event one does not."""
    j = tmp_path / "v.json"
    rc = main(["validate", "--renderer", "python:toy_renderers:black", "--scenes", "disk-light-plane",
               "--store", str(tmp_path / "s"), "--no-progress", "--json", str(j)])
    rows = {r["name"]: r for r in json.loads(j.read_text())["results"]}
    assert rc == 1
    assert rows["image-mean"]["status"] == "INCONCLUSIVE" and "renders black" in rows["image-mean"]["reason"]
    assert rows["seeds"]["status"] == "FAIL" and "all zero" in rows["seeds"]["message"]


def test_an_error_raised_while_an_interrupt_unwinds_ends_as_the_interrupt(tmp_path, monkeypatch, capsys):
    """Cleanup code that breaks during Ctrl-C (the zipfile's ``seek of closed file``) is part of the
    interrupt: exit 130, one line, the run marked interrupted, not a traceback and rc 1."""
    import harness.suite as R

    def breaks_while_interrupted(*a, **k):
        try:
            raise KeyboardInterrupt
        finally:
            raise ValueError("seek of closed file")

    monkeypatch.setattr(R, "run_suite", breaks_while_interrupted)
    rc = main(["suite", "--scenes", "closed-furnace-0.5", "--store", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 130 and "interrupted" in err and "Traceback" not in err
    assert RunStore(tmp_path).runs()[0]["status"] == "interrupted"
