"""CLI: scenes, estimators, export; errors are one line with exit 2."""
import os
import json
import subprocess
import sys

import pytest

from furnace.cli import main


def test_scenes_json_lists_at_least_ten(capsys):
    assert main(["scenes", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) >= 10
    assert all({"name", "summary", "estimators"} <= set(r) for r in rows)


def test_scenes_table(capsys):
    assert main(["scenes"]) == 0
    assert "closed-furnace-0.9" in capsys.readouterr().out


def test_unknown_scene_is_one_line_exit_2(capsys):
    assert main(["export", "open-furnce"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "open-furnace-diffuse" in err


def test_export_json_and_xml(tmp_path, capsys):
    p = tmp_path / "s.json"
    assert main(["export", "disk-light-plane", "--format", "json", "-o", str(p)]) == 0
    assert json.loads(p.read_text())["format"] == "furnace-scene"
    q = tmp_path / "s.xml"
    assert main(["export", "disk-light-plane", "-o", str(q)]) == 0
    assert q.read_text().startswith("<?xml")


def test_export_phong_to_mitsuba_is_refused(capsys):
    assert main(["export", "phong-furnace", "--format", "mitsuba-xml"]) == 2
    assert "no Phong" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["bogus"], ["export"], ["export", "mirror-furnace", "--width", "0"]])
def test_bad_usage_exit_2(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.startswith("furnace: error:")


def test_console_script_runs():
    r = subprocess.run([sys.executable, "-m", "furnace", "estimators", "--json"], capture_output=True, text=True)
    assert r.returncode == 0 and len(json.loads(r.stdout)) >= 10


def test_version_is_printed(capsys):
    from importlib.metadata import version
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"furnace {version('furnace')}"


def test_every_subcommand_has_help_with_an_example_and_the_exit_codes(capsys):
    from furnace.cli import EXAMPLES, build_parser
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert set(sub.choices) == set(EXAMPLES)
    for name in sub.choices:
        with pytest.raises(SystemExit) as e:
            main([name, "--help"])
        out = capsys.readouterr().out
        assert e.value.code == 0
        assert f"examples:\n  furnace {name}" in out, name
        # a comparison's status is its own (0: nothing got worse), every other command's a verdict's
        first = "exit status: 0 nothing got worse" if name in ("compare", "baseline") else "exit status: 0 every check passed"
        assert first in out.replace("\n", " ") and "143" in out.replace("\n", " "), name


def test_no_color_means_no_escape_sequences(tmp_path):
    import subprocess
    import sys
    argv = [sys.executable, "-m", "furnace", "suite", "--scenes", "closed-furnace-0.5", "--estimators", "light",
            "--no-progress", "--store", str(tmp_path)]
    env = {**os.environ, "FORCE_COLOR": "1"}
    env.pop("NO_COLOR", None)
    coloured = subprocess.run(argv, env=env, capture_output=True, text=True)
    plain = subprocess.run(argv, env={**env, "NO_COLOR": "1"}, capture_output=True, text=True)
    assert coloured.returncode == plain.returncode == 0
    assert "\x1b[" in coloured.stdout                  # (the check can see escapes where they are)
    assert "\x1b[" not in plain.stdout and "PASS" in plain.stdout
