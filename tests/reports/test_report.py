"""``furnace report``: one self-contained HTML file that a person and a browser can read."""
import base64
import io
import re

import pytest

from furnace.cli import main


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    s = str(root / "store")
    assert main(["suite", "--scenes", "open-furnace-diffuse", "sphere-light-plane", "--estimators", "mis-power",
                 "--store", s, "--no-progress"]) == 0
    # a planted +5% bias: a failing renderer the report must show with its images
    assert main(["validate", "--renderer", "reference:mis-power", "--planted-gain", "1.05", "--name", "planted",
                 "--scenes", "closed-furnace-0.5", "--store", s, "--no-progress"]) == 1
    assert main(["bench", "--scenes", "open-furnace-diffuse", "--estimators", "uniform", "brdf", "mis-power",
                 "--no-mitsuba", "--budget", "1.5", "--rounds", "3", "--size", "8", "--store", s,
                 "--no-progress", "--report", str(root / "r1")]) == 0
    from harness.store import RunStore
    runs = [r["run_id"] for r in RunStore(s).runs()][::-1]        # oldest first: suite, validate, bench
    assert main(["report", *runs, "-o", str(root / "all"), "--store", s]) == 0
    return root, runs


def _imgs(page):
    return re.findall(r'<img src="([^"]*)"', page)


def test_the_page_is_self_contained_and_every_image_is_a_png(store):
    root, _ = store
    page = (root / "all" / "index.html").read_text()
    srcs = _imgs(page)
    assert len(srcs) >= 5
    import matplotlib.image as mpimg
    for src in srcs:
        assert src.startswith("data:image/png;base64,")
        raw = base64.b64decode(src.split(",", 1)[1])
        assert raw[:8] == b"\x89PNG\r\n\x1a\n"
        assert mpimg.imread(io.BytesIO(raw), format="png").shape[0] > 50
    assert not re.search(r'(src|href)="(https?:|//)', page)
    assert "<script" not in page and "<link" not in page
    pngs = sorted(p.name for p in (root / "all").glob("*.png"))
    assert len(pngs) == len(srcs)              # every embedded plot is also beside the page
    assert any(p.startswith("convergence-") for p in pngs) and any(p.startswith("efficiency-") for p in pngs)


def test_the_answers_come_first_and_name_the_failing_renderer(store):
    root, _ = store
    page = (root / "all" / "index.html").read_text()
    answers = page[page.index("<h2>Answers</h2>"):page.index("<h2>Verdict")]
    assert "Is every renderer unbiased?" in answers and "cheapest per unit error" in answers
    assert "biased or wrong" in answers and "unbiased within the target on every judged case" in answers
    # the failing case: in the table of rows that did not pass, and with its per-pixel images and FLIP
    assert "closed-furnace-0.5 / planted" in page[page.index("Failing, inconclusive"):]
    assert re.search(r"<h3>closed-furnace-0.5 / planted <span class=FAIL>FAIL</span></h3><img", page)
    assert any(p.name.startswith("case-") and "planted" in p.name for p in (root / "all").glob("*.png"))


def test_reproduction_details_and_bench_tables(store):
    root, runs = store
    page = (root / "all" / "index.html").read_text()
    tail = page[page.index("<h2>Reproduce</h2>"):]
    for rid in runs:
        assert rid in tail
    assert "cores" in tail and "numpy" in tail and "&quot;seed&quot;: 0" in tail
    bench = page[page.index("<h2>Bench"):]
    assert "efficiency 1/s" in bench and "to 0.1%" in bench and "0 (exact)" in bench


def test_bench_report_includes_the_latest_verdict(store):
    root, _ = store
    page = (root / "r1" / "index.html").read_text()
    assert "Is every renderer unbiased?" in page and "<h2>Bench" in page


def test_an_exact_contestant_gets_a_note_not_an_empty_curve(store):
    root, _ = store
    page = (root / "r1" / "index.html").read_text()
    # brdf is exact on the open furnace (cosine sampling of a Lambertian under a uniform sky)
    assert "exact (zero variance, not plotted): brdf" in page


def test_the_plan_table_says_where_the_precision_rounds_may_take_a_plan_from_the_image_means():
    """The report's plan table: an undeclared images-only case (most_batches above EXTEND_MAX x its
    batches) says how far its precision rounds may go and how its pilot was read (its pixels
    guarded by its image means, its batches for their spread's lower quantile:
    ``first_stage_quantile``; a result written before that rule: the median, or below it,
    ``means_quantile``); the others do not."""
    from reports.html import _plans
    plan = {"batches": 24, "spp": 100, "set_by": "image-mean", "planned_over_limit": 1.2}
    res = {"results": [], "plans": {"a / cmd:x": {**plan, "most_batches": 215, "means_quantile": 0.5},
                                    "c / cmd:y": {**plan, "most_batches": 380, "means_quantile": 0.85},
                                    "d / cmd:z": {**plan, "most_batches": 480, "first_stage_quantile": 0.03,
                                                  "expected_batches": 47},
                                    "b / reference:light": {**plan, "most_batches": 96, "first_stage_quantile": None}}}
    rows = _plans(res).split("<tr>")
    a, c, d, b = (next(r for r in rows if name in r)
                  for name in ("a / cmd:x", "c / cmd:y", "d / cmd:z", "b / reference:light"))
    assert "up to 215 batches if its spread is wider (planned at the pilot's median)" in a and "up to" not in b
    assert "up to 380 batches if its spread is wider (planned low, at an 85% lower confidence bound of the pilot's variance)" in c
    assert ("up to 480 batches if its spread is wider (planned from each pixel's spread, guarded by the image "
            "means; its batches for their spread's 3% lower quantile; its round expected to take it to 47)") in d
