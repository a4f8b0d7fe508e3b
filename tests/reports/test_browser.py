"""The report as a person sees it: rendered by a real headless browser (Debian's chromium),
every image loaded, no console error, a screenshot saved. Skips where no browser exists.

The browser loads a copy of the page with a small probe appended (the report itself has no
script): after the load event it writes how many images decoded into the DOM, which
``--dump-dom`` prints. Console messages come from chromium's log (``INFO:CONSOLE``). The probe
is shown to catch a broken image and a script error on a deliberately broken page."""
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from furnace.cli import main

BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
pytestmark = pytest.mark.skipif(BROWSER is None, reason="no headless browser (apt-get install chromium)")

PROBE = """<script>window.addEventListener('load', () => {
const imgs = Array.from(document.images);
const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).length;
document.body.setAttribute('data-probe', imgs.length + ' images, ' + bad + ' broken');});</script>"""

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000"]


def _browse(page: Path, tmp: Path, *extra):
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    p = subprocess.run([BROWSER, *FLAGS, f"--user-data-dir={profile}", *extra, page.as_uri()],
                       capture_output=True, text=True, timeout=120)
    console = [ln for ln in p.stderr.splitlines() if ":CONSOLE" in ln]
    return p, console


def _probe(page: Path, tmp: Path):
    probed = tmp / f"probed-{page.parent.name}.html"
    probed.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    p, console = _browse(probed, tmp, "--dump-dom")
    m = re.search(r'data-probe="(\d+) images, (\d+) broken"', p.stdout)
    assert m, p.stdout[-2000:] + p.stderr[-2000:]
    return int(m.group(1)), int(m.group(2)), console


def test_the_probe_catches_a_broken_page(tmp_path):
    bad = tmp_path / "bad" / "index.html"
    bad.parent.mkdir()
    bad.write_text('<!DOCTYPE html><html><body><img src="data:image/png;base64,AAAA"><img src="missing.png">'
                   '<script>undefinedFunction();</script></body></html>')
    n, broken, console = _probe(bad, tmp_path)
    assert (n, broken) == (2, 2)
    assert any("undefinedFunction" in c for c in console)


def test_the_report_renders_in_a_browser(tmp_path):
    s = str(tmp_path / "store")
    assert main(["validate", "--renderer", "reference:mis-power", "--planted-gain", "1.05", "--name", "planted",
                 "--scenes", "closed-furnace-0.5", "open-furnace-diffuse", "--store", s, "--no-progress"]) == 1
    assert main(["bench", "--scenes", "open-furnace-diffuse", "sphere-light-plane", "--estimators", "uniform",
                 "brdf", "light", "mis-power", "--no-mitsuba", "--budget", "2", "--rounds", "3", "--size", "8",
                 "--store", s, "--no-progress", "--report", str(tmp_path / "r")]) == 0
    page = tmp_path / "r" / "index.html"
    n, broken, console = _probe(page, tmp_path)
    assert n >= 6 and broken == 0, (n, broken)
    assert console == [], console
    shot = Path(os.environ.get("FURNACE_SCREENSHOT_DIR", tmp_path)) / "report.png"
    shot.parent.mkdir(parents=True, exist_ok=True)
    p, console = _browse(page, tmp_path, f"--screenshot={shot}", "--window-size=1280,2400")
    assert console == [], console
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 50_000, p.stderr[-2000:]
    print(f"screenshot: {shot}")
