"""What a probe from a fresh clone found (issue 24), each with a test that failed before its fix:
a renderer's bytes, XML that CI refuses, run ids that leave the store, a float32 floor, options
that do nothing, a scene that verifies nothing, a killed run, scene files and python: renderers
that gave tracebacks, failures found only after the rendering, a damaged store, and small ones."""
import json
import os
import signal
import sqlite3
import stat
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from furnace.cli import main
from harness.store import RunStore

ROOT = Path(__file__).parents[2]
FIX = ROOT / "tests" / "fixtures"


def _script(tmp_path, name, body) -> str:
    p = tmp_path / name
    p.write_text("#!/bin/sh\n" + body)
    p.chmod(p.stat().st_mode | stat.S_IEXEC)
    return str(p)


# ------------------------------------------------------------------ 1, 2: a renderer's bytes
def test_a_renderer_printing_any_bytes_fails_its_cases_and_the_json_and_junit_stay_valid(tmp_path, capsys):
    """Non-UTF-8 bytes, colour codes and NUL on stderr, then exit 3: once a UnicodeDecodeError
    that ended the whole run (rc 1, traceback), and JUnit that xml.etree refused."""
    bad = _script(tmp_path, "bad.sh", "printf '\\377\\033[31mred \\033[0m\\000 oops\\n' >&2; exit 3\n")
    j, x = tmp_path / "v.json", tmp_path / "v.xml"
    rc = main(["validate", "--renderer", f"cmd:{bad} {{output}}", "--scenes", "closed-furnace-0.5", "mirror-furnace",
               "--store", str(tmp_path / "s"), "--no-progress", "--json", str(j), "--junit", str(x),
               "--name", "bad\x07\x1b[1mname"])
    assert rc == 1
    rows = json.loads(j.read_text())["results"]
    renders = [r for r in rows if r["name"] == "render"]
    assert len(renders) == 2 and all(r["status"] == "FAIL" and "exit status 3" in r["message"] for r in renders)
    tree = ET.parse(x)                                    # a strict parser: it refused the file before
    text = ET.tostring(tree.getroot(), encoding="unicode")
    assert "\x1b" not in text and "\x00" not in text and "\x07" not in text and "oops" in text
    assert tree.getroot().get("failures") == str(sum(r["status"] == "FAIL" for r in rows))


def test_a_command_that_leaves_a_child_holding_its_output_is_not_called_hung(tmp_path, capsys):
    """Exit 0 with a background child that keeps stdout open: once 'timed out' after --timeout;
    now the command's own exit is what counts, and the child goes with its process group."""
    marker = f"furnace-probe-{os.getpid()}"
    s = _script(tmp_path, "bg.sh", f"sleep 30 {marker} 2>/dev/null & sleep 30 &\nexit 0\n")
    t0 = time.monotonic()
    rc = main(["validate", "--renderer", f"cmd:{s} {{output}}", "--scenes", "mirror-furnace", "--timeout", "20",
               "--store", str(tmp_path / "s"), "--no-progress", "--json", str(tmp_path / "v.json")])
    msgs = [r["message"] for r in json.loads((tmp_path / "v.json").read_text())["results"] if r["name"] == "render"]
    assert rc == 1 and "wrote no EXR" in msgs[0] and "timed out" not in msgs[0]
    assert time.monotonic() - t0 < 15


# ------------------------------------------------------------------ 3: run ids from the store
def test_a_run_id_read_from_the_store_cannot_name_a_path_outside_it(tmp_path, capsys):
    store = tmp_path / "s"
    argv = ["suite", "--scenes", "closed-furnace-0.5", "--estimators", "brdf-rr-albedo", "--store", str(store),
            "--no-progress"]
    assert main(argv) == 0
    with sqlite3.connect(store / "index.sqlite") as db:
        db.execute("UPDATE runs SET run_id = '../../../escaped'")
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 2
    assert "is not a run id" in capsys.readouterr().err
    assert not (tmp_path.parent / "escaped.json").exists() and not any(tmp_path.parent.glob("escaped*"))
    with pytest.raises(Exception, match="not a run id"):
        RunStore(store).result_path("../x")


# ------------------------------------------------------------------ 5: the float32 floor
def _exact(dtype, scale=1.0):
    import analytic_scenes as A

    def render(scene, spp, seed):
        ref = A.get("mirror-furnace").reference(scene).value
        return (np.where(np.isfinite(ref), ref, 0.0) * scale).astype(dtype)
    return render


def test_an_exact_float32_renderer_is_judged_against_its_formats_floor_and_float64_stays_strict(tmp_path):
    import furnace
    # one float32 ulp below the answer (1 - 2^-23 in float32): a bias of about -1e-7, what once FAILed
    f32 = furnace.validate(_exact(np.float32, 1 - 2.0 ** -23), ["mirror-furnace"], store=tmp_path, diagnostics=False)
    mean = next(r for r in f32.rows if r.check.name == "image-mean")
    assert mean.status == "PASS" and "rounding floor" in mean.check.message, mean.check.message
    f64 = furnace.validate(_exact(np.float64, 1 - 2.0 ** -23), ["mirror-furnace"], store=tmp_path, diagnostics=False)
    assert next(r for r in f64.rows if r.check.name == "image-mean").status == "FAIL"
    # a float32 bias well above the floor still fails
    big = furnace.validate(_exact(np.float32, 1 - 1e-5), ["mirror-furnace"], store=tmp_path, diagnostics=False)
    assert next(r for r in big.rows if r.check.name == "image-mean").status == "FAIL"


# ------------------------------------------------------------------ 7: options that do nothing
@pytest.mark.parametrize("argv, msg", [
    (["suite", "--planted-gain", "1.5"], "--planted-gain applies to the renderer under test"),
    (["suite", "--pixel-filter", "foo"], "--pixel-filter applies"),
    (["suite", "--timeout", "0"], "timeout must be a number > 0"),
    (["suite", "--timeout", "nan"], "timeout must be a number > 0"),
    (["suite", "--name", "x"], "--name applies"),
    (["validate", "--renderer", "reference:brdf", "--timeout", "5"], "--timeout applies to cycles, luxcore and cmd:"),
    (["validate", "--renderer", "mitsuba", "--scene-format", "json"], "--scene-format applies to cmd:"),
    (["validate", "--renderer", "reference:brdf", "--mitsuba-variant", "scalar_rgb"], "to Mitsuba only"),
    (["validate", "--renderer", "mitsuba", "--independent-pixels"], "by its adapter"),
    (["suite", "--renderer", "reference:brdf", "--estimators", "light"], "--estimators names our tracer's"),
])
def test_an_option_that_would_do_nothing_is_refused(tmp_path, capsys, argv, msg):
    assert main(argv + ["--store", str(tmp_path / "s"), "--no-progress"]) == 2
    assert msg in capsys.readouterr().err


# ------------------------------------------------------------------ 8: stored image paths
def test_the_report_finds_a_runs_images_from_another_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["suite", "--scenes", "disk-light-plane", "--estimators", "broken:light-pdf-x2", "--no-progress"]) == 1
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    capsys.readouterr()
    assert main(["report", "--store", str(tmp_path / ".furnace"), "-o", str(tmp_path / "r")]) == 0
    html = (tmp_path / "r" / "index.html").read_text()
    assert "is gone" not in html and "Per-pixel images" in html and "data:image/png" in html


# ------------------------------------------------------------------ 9: a scene that verifies nothing
def test_a_scene_without_light_is_refused(tmp_path, capsys):
    import analytic_scenes as A
    from analytic_scenes import export as X
    s = A.get("closed-furnace-0.5").scene(8, 8)
    dark = X.scene_to_data(s)
    for o in dark["objects"]:
        o["emitter"] = None
    dark["environment"] = None
    f = tmp_path / "dark.json"
    f.write_text(json.dumps(dark))
    assert main(["validate", "--renderer", "reference:brdf", "--scene-file", str(f), "--store", str(tmp_path / "s"),
                 "--no-progress"]) == 2
    assert "no light" in capsys.readouterr().err


# ------------------------------------------------------------------ 10: a killed run
def test_a_run_whose_process_was_killed_is_stale_and_leaves_no_workers(tmp_path):
    store = tmp_path / "s"
    p = subprocess.Popen([sys.executable, "-m", "furnace", "suite", "--scenes", "closed-furnace-0.9", "--estimators",
                          "mis-power", "light", "--profile", "full", "--store", str(store), "--no-progress",
                          "--workers", "2"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        def children():
            try:
                return [int(c) for c in Path(f"/proc/{p.pid}/task/{p.pid}/children").read_text().split()]
            except OSError:
                return []

        # A slow machine may write the pilot's first batch before the pool is up, so wait for both.
        t0 = time.time()
        while time.time() - t0 < 120 and p.poll() is None and not (
                list((store / "batches").rglob("*.npz")) and children()):
            time.sleep(0.2)
        assert p.poll() is None, "the run ended before it could be killed"
        children = children()
        assert children, "the pool's workers should be up"
        p.send_signal(signal.SIGKILL)
        p.wait(10)
        t0 = time.time()
        while time.time() - t0 < 10 and any(Path(f"/proc/{c}").exists() for c in children):
            time.sleep(0.1)
        alive = [c for c in children if Path(f"/proc/{c}").exists() and "zombie" not in
                 Path(f"/proc/{c}/status").read_text().lower()]
        assert alive == []
    finally:
        if p.poll() is None:
            p.kill()
        p.wait(30)
    runs = RunStore(store).runs()
    assert [r["status"] for r in runs] == ["stale"]
    rc = subprocess.run([sys.executable, "-m", "furnace", "runs", "--store", str(store)], cwd=ROOT,
                        capture_output=True, text=True)
    assert "stale" in rc.stdout


# ------------------------------------------------------------------ 11: scene files
@pytest.mark.parametrize("content, msg", [
    (b"\xff\xfe not utf-8", "not UTF-8"),
    (b'{"x": ' + b"9" * 5000 + b"}", "malformed"),
    (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
])
def test_a_scene_file_that_is_not_a_scene_is_one_line(tmp_path, capsys, content, msg):
    f = tmp_path / "s.json"
    f.write_bytes(content)
    assert main(["validate", "--renderer", "reference:brdf", "--scene-file", str(f), "--store", str(tmp_path / "s"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("field, value, msg", [
    ("radius", 1e160, "radius must be at most"),
    ("radiance", 1e308, "radiance must be"),
])
def test_scene_values_whose_powers_overflow_are_refused(tmp_path, capsys, field, value, msg):
    import analytic_scenes as A
    from analytic_scenes import export as X
    d = X.scene_to_data(A.get("sphere-light-plane").scene(8, 8))
    obj = next(o for o in d["objects"] if o["shape"]["kind"] == "sphere")
    if field == "radius":
        obj["shape"]["radius"] = value
    else:
        obj["emitter"]["radiance"] = [value] * 3
    f = tmp_path / "s.json"
    f.write_text(json.dumps(d))
    assert main(["validate", "--renderer", "reference:brdf", "--scene-file", str(f), "--store", str(tmp_path / "s"),
                 "--no-progress"]) == 2
    assert msg in capsys.readouterr().err


# ------------------------------------------------------------------ 12: python: renderers
def test_a_python_renderer_that_cannot_import_or_exits_is_one_line_or_a_fail(tmp_path, capsys, monkeypatch):
    (tmp_path / "broken_mod.py").write_text("raise RuntimeError('boom at import')\n")
    (tmp_path / "syntax_mod.py").write_text("def render(:\n")
    (tmp_path / "exiting_mod.py").write_text("import sys\ndef render(scene, spp, seed):\n    sys.exit(4)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for spec in ("python:broken_mod:render", "python:syntax_mod:render", "python:..:x"):
        assert main(["validate", "--renderer", spec, "--scenes", "mirror-furnace", "--store", str(tmp_path / "s"),
                     "--no-progress"]) == 2, spec
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert main(["validate", "--renderer", "python:exiting_mod:render", "--scenes", "mirror-furnace", "--store",
                 str(tmp_path / "s"), "--no-progress"]) == 1
    assert "sys.exit(4)" in capsys.readouterr().out


# ------------------------------------------------------------------ 13: found only after the rendering
def test_a_read_only_store_is_refused_before_anything_renders(tmp_path, capsys):
    store = tmp_path / "s"
    argv = ["suite", "--scenes", "closed-furnace-0.5", "--estimators", "brdf-rr-albedo", "--store", str(store),
            "--no-progress"]
    assert main(argv) == 0
    for p in [store, *store.rglob("*")]:
        p.chmod(p.stat().st_mode & ~0o222)
    try:
        if os.access(store, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        capsys.readouterr()
        t0 = time.monotonic()
        assert main(argv + ["--resume"]) == 2
        assert "read-only" in capsys.readouterr().err or "not writable" in capsys.readouterr().err
        assert time.monotonic() - t0 < 5
    finally:
        for p in [store, *store.rglob("*")]:
            p.chmod(p.stat().st_mode | 0o200)


def test_a_store_it_cannot_write_is_refused_before_anything_renders(tmp_path, capsys, monkeypatch):
    """The same, where the test runs as root (who may write anything): the store says it is not
    writable, and nothing renders."""
    store = tmp_path / "s"
    argv = ["suite", "--scenes", "closed-furnace-0.5", "--estimators", "brdf-rr-albedo", "--store", str(store),
            "--no-progress"]
    assert main(argv) == 0
    import harness.store as S
    real = S.os.access
    monkeypatch.setattr(S.os, "access", lambda p, mode: False if mode == os.W_OK and str(p).startswith(str(store))
                        else real(p, mode))
    rendered = []
    import harness.runner as R
    real_render = R._render_task
    monkeypatch.setattr(R, "_render_task", lambda *a, **k: rendered.append(1) or real_render(*a, **k))
    capsys.readouterr()
    assert main(argv + ["--resume"]) == 2
    assert "not writable" in capsys.readouterr().err and rendered == []


def test_a_long_or_markup_name_renders_and_prints(tmp_path, capsys):
    rc = main(["validate", "--renderer", "python:toy_renderers:good", "--name", "[/]" + "n" * 300, "--scenes",
               "mirror-furnace", "--store", str(tmp_path / "s"), "--no-progress"]) if str(FIX) in sys.path else None
    if rc is None:
        sys.path.insert(0, str(FIX))
        rc = main(["validate", "--renderer", "python:toy_renderers:good", "--name", "[/]" + "n" * 300, "--scenes",
                   "mirror-furnace", "--store", str(tmp_path / "s"), "--no-progress"])
    out = capsys.readouterr().out
    assert rc in (0, 3) and "[/]nnn" in out
    assert main(["validate", "--renderer", "python:toy_renderers:good", "--name", "[red]x", "--scenes",
                 "mirror-furnace", "--store", str(tmp_path / "s2"), "--no-progress"]) in (0, 3)
    assert "[red]x" in capsys.readouterr().out


# ------------------------------------------------------------------ 14: a damaged store
def _store_with_a_run(tmp_path, capsys):
    store = tmp_path / "s"
    argv = ["suite", "--scenes", "closed-furnace-0.5", "--estimators", "brdf-rr-albedo", "--store", str(store),
            "--no-progress", "--json"]
    assert main(argv + [str(tmp_path / "a.json")]) == 0
    capsys.readouterr()
    return store, argv


def test_edited_or_misshapen_batches_and_index_rows_are_recomputed(tmp_path, capsys):
    store, argv = _store_with_a_run(tmp_path, capsys)
    files = sorted((store / "batches").rglob("*.npz"))
    with np.load(files[0]) as z:                      # x1.5 after it was written
        arrays = {k: z[k] for k in z.files}
    arrays["mean"] = arrays["mean"] * 1.5
    np.savez(files[0], **arrays)
    with np.load(files[1]) as z:                      # a valid file of the wrong shape
        arrays = {k: z[k] for k in z.files}
    arrays["mean"] = np.zeros((2, 2, 3))
    np.savez(files[1], **arrays)
    with sqlite3.connect(store / "index.sqlite") as db:
        rows = db.execute("SELECT rowid FROM batches ORDER BY rowid").fetchall()
        db.execute("UPDATE batches SET meta = 'not json' WHERE rowid = ?", rows[2])
        db.execute("UPDATE batches SET spp = 'abc' WHERE rowid = ?", rows[3])
    assert main(argv + [str(tmp_path / "b.json"), "--resume"]) == 0
    assert "4 batches rendered" in capsys.readouterr().out
    a, b = (json.loads((tmp_path / f).read_text())["results"] for f in ("a.json", "b.json"))
    assert [r["p_value"] for r in a] == [r["p_value"] for r in b]


def test_a_damaged_index_says_how_to_recover_and_is_rebuilt_from_the_batch_files(tmp_path, capsys):
    store, argv = _store_with_a_run(tmp_path, capsys)
    (store / "index.sqlite").write_bytes(b"garbage" * 100)
    assert main(["runs", "--store", str(store)]) == 2
    err = capsys.readouterr().err
    assert "--rebuild-index" in err and len(err.strip().splitlines()) == 1
    assert main(["runs", "--store", str(store), "--rebuild-index"]) == 0
    assert main(argv + [str(tmp_path / "b.json"), "--resume"]) == 0
    assert "0 batches rendered" in capsys.readouterr().out
    (store / "index.sqlite").unlink()
    (store / "index.sqlite").mkdir()
    assert main(["runs", "--store", str(store)]) == 2
    assert "is not a file" in capsys.readouterr().err


def test_a_stored_result_of_the_wrong_structure_is_one_line(tmp_path, capsys):
    store, _ = _store_with_a_run(tmp_path, capsys)
    res = next((store / "results").glob("*.json"))
    for text in ("[1, 2]", json.dumps({"format": "furnace-verdict/1", "results": 5})):
        res.write_text(text)
        assert main(["report", "--store", str(store), "-o", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err


# ------------------------------------------------------------------ 15: small ones
def test_template_fields_take_format_specs_and_refuse_attribute_access(tmp_path, capsys):
    from harness.renderers import RendererSpec
    RendererSpec.parse("cmd:r {seed:08d} {spp:>6} {output}")
    for t in ("cmd:r {spp.real} {output}", "cmd:r {spp[0]} {output}"):
        assert main(["validate", "--renderer", t, "--store", str(tmp_path / "s")]) == 2
        assert "no attribute or index access" in capsys.readouterr().err


def test_reading_a_store_that_does_not_exist_creates_nothing(tmp_path, capsys):
    for argv in (["runs", "--store", str(tmp_path / "typo")], ["report", "--store", str(tmp_path / "typo2"), "-o",
                                                              str(tmp_path / "r")]):
        assert main(argv) == 2
        assert "no run store" in capsys.readouterr().err
    assert not (tmp_path / "typo").exists() and not (tmp_path / "typo2").exists()


def test_runs_prints_whole_run_ids_and_counts_in_words(tmp_path, capsys, monkeypatch):
    store, _ = _store_with_a_run(tmp_path, capsys)
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["runs", "--store", str(store)]) == 0
    out = capsys.readouterr().out
    rid = RunStore(store).runs()[0]["run_id"]
    assert rid in out and "pass" in out and "{" not in out


def test_the_diagnose_hint_keeps_the_runs_options(tmp_path, capsys):
    assert main(["suite", "--scenes", "disk-light-plane", "--estimators", "broken:light-pdf-x2", "--target-bias",
                 "0.02", "--store", str(tmp_path / "s"), "--no-progress"]) == 1
    hint = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("next:"))
    assert "--target-bias 0.02" in hint


def test_a_run_with_a_report_prints_no_colour_science_warning(tmp_path):
    r = subprocess.run([sys.executable, "-m", "furnace", "suite", "--scenes", "mirror-furnace", "--estimators",
                        "mis-power", "--store", str(tmp_path / "s"), "--no-progress", "--report", str(tmp_path / "r")],
                       cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "Warning" not in r.stderr and "SciPy" not in r.stderr + r.stdout
