"""``--budget SECONDS``: the cases a budget can verify at the target are said before the main
batches render, the rest are left out whole (SKIP rows with what they would need), never given
fewer samples; a resumed run fits the same cases."""
import json

import pytest

from furnace.cli import main
from harness.suite.plan import budget_groups, fit_budget

ARGS = ["suite", "--scenes", "closed-furnace-0.5", "sphere-light-plane", "--estimators", "mis-power", "light",
        "--no-progress", "--workers", "1"]


# ------------------------------------------------------------------ the choice itself
def test_cheapest_groups_first_within_the_budget():
    secs = {"a": 1.0, "b": 2.0, "c": 4.0, "d": 8.0}
    assert fit_budget(secs, [["a"], ["b"], ["c"], ["d"]], 7.0) == {"a", "b", "c"}
    assert fit_budget(secs, [["a"], ["b"], ["c"], ["d"]], 0.5) == set()
    # two processes halve the wall time of the same seconds
    assert fit_budget(secs, [["a"], ["b"], ["c"], ["d"]], 7.5, workers=2) == {"a", "b", "c", "d"}
    # cases judged together stay together: b and d cost 10 as a group, so only a and c fit in 7
    assert fit_budget(secs, [["a"], ["b", "d"], ["c"]], 7.0) == {"a", "c"}
    # a case of unknown cost is never fitted (and never takes its group with it silently)
    assert fit_budget({"a": 1.0, "b": None}, [["a"], ["b"]], 100.0) == {"a"}


def test_groups_join_linked_cases():
    groups = budget_groups(["a", "b", "c", "d", "e"], [("a", "c"), ("c", "e"), ("x", "a")])
    assert sorted(map(sorted, groups)) == [["a", "c", "e"], ["b"], ["d"]]


# ------------------------------------------------------------------ the command
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("budget")
    # the four cases' plans cost about 0.2 s to 3 s here; a budget of 1.5 s fits some, not all
    assert main(ARGS + ["--plan", "--budget", "1.5", "--store", str(d / "p"), "--json", str(d / "plan.json")]) == 0
    rc = main(ARGS + ["--budget", "1.5", "--store", str(d / "s"), "--json", str(d / "run.json")])
    rc2 = main(ARGS + ["--budget", "1.5", "--store", str(d / "s"), "--resume", "--json", str(d / "resumed.json")])
    rc3 = main(ARGS + ["--budget", "1000", "--store", str(d / "s3"), "--json", str(d / "all.json")])
    return {k: json.loads((d / f"{k}.json").read_text()) for k in ("plan", "run", "resumed", "all")}, (rc, rc2, rc3)


def test_a_budget_leaves_out_whole_cases_and_says_what_they_need(runs):
    docs, (rc, _, _) = runs
    b = docs["run"]["budget"]
    # (which cases 1.5 s affords depends on this machine's speed: the rules below hold for any choice)
    assert b["seconds"] == 1.5 and len(b["verified"]) + len(b["left_out"]) == 4, b
    assert b["predicted_seconds"] + b["spent_seconds"] <= 1.5 and b["overhead_per_batch"] >= 0
    names = {r["case"] for r in docs["run"]["results"]}
    assert set(b["verified"]) | set(b["left_out"]) <= names
    for name, need in b["left_out"].items():
        rows = [r for r in docs["run"]["results"] if r["case"] == name]
        assert rows and all(r["status"] == "SKIP" and "--budget 1.5 s: left out" in r["message"] for r in rows)
        assert need["predicted_seconds"] > 0 and need["batches"] >= 1 and need["spp"] >= 1
    # every verified case was given its whole plan: the same batches x spp as without a budget
    for name in b["verified"]:
        p, q = docs["run"]["plans"][name], docs["all"]["plans"][name]
        assert (p["batches"], p["spp"]) == (q["batches"], q["spp"])
        assert all(r["status"] != "SKIP" or "--budget" not in r["message"]
                   for r in docs["run"]["results"] if r["case"] == name)
    # nothing failed, and cases asked for were not verified: exit 3, as for an inconclusive run
    assert rc == 3 or not b["left_out"]


def test_the_cheapest_cases_are_the_ones_verified(runs):
    docs, _ = runs
    b = docs["run"]["budget"]
    worst_kept = max(docs["all"]["plans"][n]["predicted_seconds"] or 0 for n in b["verified"])
    assert all(v["predicted_seconds"] >= 0.5 * worst_kept for v in b["left_out"].values())


def test_the_plan_says_the_same_up_front(runs):
    docs, rcs = runs
    assert set(docs["plan"]["budget"]["verified"]) | set(docs["plan"]["budget"]["left_out"]) == \
        set(docs["plan"]["plans"])
    assert docs["all"]["budget"]["left_out"] == {} and len(docs["all"]["budget"]["verified"]) == 4
    assert rcs[2] == 0                       # (a budget that fits everything: a plain PASS)


def test_the_choice_is_printed_before_the_main_batches(tmp_path, capsys):
    # 10 ms: less than the references and pilots took, on any machine: every case is left out
    assert main(ARGS + ["--budget", "0.01", "--store", str(tmp_path / "s"), "--json", str(tmp_path / "r.json")]) == 3
    out = " ".join(capsys.readouterr().out.split())      # (a long line may wrap)
    first = out.index("--budget 0.01 s: verifies 0 of 4 planned cases")
    assert first < out.index("passed,") and "left out" in out[first:]
    assert "nothing was verified" in out or "left out by --budget, not verified (exit 3)" in out
    d = json.loads((tmp_path / "r.json").read_text())
    assert {r["status"] for r in d["results"]} == {"SKIP"}
    main_batches = [r for r in d["results"] if r.get("batches")]
    assert not main_batches                  # (no case rendered its main batches)


def test_a_resumed_budget_run_fits_the_same_cases(runs):
    docs, (rc, rc2, _) = runs
    a, b = docs["run"], docs["resumed"]
    assert rc == rc2 and a["budget"]["verified"] == b["budget"]["verified"]
    assert a["budget"]["left_out"].keys() == b["budget"]["left_out"].keys()
    strip = lambda d: [(r["case"], r["name"], r["status"], r.get("statistic")) for r in d["results"]]  # noqa: E731
    assert strip(a) == strip(b)


def test_a_budget_must_be_positive(capsys):
    assert main(ARGS + ["--budget", "0"]) == 2
    err = capsys.readouterr().err
    assert "budget" in err and "Traceback" not in err


def test_a_resumed_run_replays_the_runs_precision_round_cut(tmp_path):
    """The wall clock cuts a precision round in the run that meets it; the run stores that, and its
    resumption (whose reused batches take no time, so its clock would cut nothing) cuts the same
    round: the same batches, the same verdict. A run whose rounds all fitted stores that too."""
    from harness.suite.budget import BudgetRecord
    f = tmp_path / "budget.json"
    first = BudgetRecord(f, 1.5)
    first.choose(1.5, 0.1, 0.0, [])
    assert first.cut(0, lambda: False) is False and first.cut(1, lambda: True) is True
    assert json.loads(f.read_text())["precision_cut"] == 1
    resumed = BudgetRecord(f, 1.5)
    assert [resumed.cut(k, lambda: False) for k in range(3)] == [False, True, False]
    g = tmp_path / "fitted.json"
    ran = BudgetRecord(g, 1.5)
    ran.choose(1.5, 0.1, 0.0, [])
    assert not ran.cut(0, lambda: False)
    ran.rounds_done()
    again = BudgetRecord(g, 1.5)
    assert not any(again.cut(k, lambda: True) for k in range(3))
    # another budget's record is not this one's
    assert BudgetRecord(g, 2.0).data is None


def test_a_budget_fits_an_undeclared_images_only_renderer_at_its_bounds_seconds(tmp_path, monkeypatch, capsys):
    """A renderer that reports images only and does not declare independent pixels is planned from
    its pilot's pixels guarded by its image means, its first batches for their spread's 3% lower
    quantile, and ``--plan`` says so and how far its precision rounds may go (4x the samples the
    means' 90% bound would plan: 9x its own batches or more). A ``--budget``, whose clock may cut
    those rounds, renders the same kind of plan but fits it at the seconds of the bound's plan
    (room for the rounds), and says so: the same pilot (one seed), so the same variance estimate
    and information limit."""
    from harness.suite.plan import FIRST_STAGE_QUANTILE
    from reports.verdict import means_plan_words
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).parent.parent / "fixtures"))
    args = ["validate", "--renderer", "python:planted:correct", "--scenes", "sphere-light-plane", "--plan",
            "--no-progress", "--workers", "1"]
    docs, printed = [], []
    for extra, name in (([], "free"), (["--budget", "1000"], "budget")):
        assert main(args + extra + ["--store", str(tmp_path / name), "--json", str(tmp_path / f"{name}.json")]) == 0
        docs.append(json.loads((tmp_path / f"{name}.json").read_text()))
        printed.append(" ".join(capsys.readouterr().out.split()))
    (free,), (budgeted,) = (list(d["plans"].values()) for d in docs)
    # (the plans' variances: the information limit is proportional to them, whichever batch count
    # each run's timing batch made cheapest)
    assert free["limit_spp"] == pytest.approx(budgeted["limit_spp"], rel=1e-9), (free, budgeted)
    assert free["first_stage_quantile"] == budgeted["first_stage_quantile"] == FIRST_STAGE_QUANTILE
    for p, out in zip((free, budgeted), printed):
        assert p["most_batches"] >= 6 * p["batches"]      # (4x the bound's samples: 9x its own batches or more)
        assert p["most_batches"] > p["expected_batches"] > p["batches"]
        assert (f"planned {means_plan_words(p)} (Stein's round is expected to take it to {p['expected_batches']} "
                "batches") in out and f"may take it to {p['most_batches']} batches" in out
    # the budget fits the bound plan's seconds, the harness's own per batch on top (about 2.2x the
    # plan's on a quiet machine; the same where a loaded one timed its samples as free)
    assert budgeted["room_seconds"] >= budgeted["predicted_seconds"] and free["room_seconds"] is not None
    assert docs[1]["budget"]["predicted_seconds"] >= budgeted["room_seconds"] * (1 - 1e-9)
    said = [n for n in docs[1]["notes"] if "fitted into the budget at the seconds" in n]
    assert said and "python:correct" in said[0] and not any("fitted into the budget" in n for n in docs[0]["notes"])
