"""The layers run one way (import-linter contracts in pyproject.toml), no module
imports itself through others, and no import of our own is hidden behind
``except ImportError``."""
import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("furnace", "reports", "harness", "estimators", "analytic_scenes")


def _lint(root: Path) -> subprocess.CompletedProcess:
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter is not installed (pip install -e '.[dev]')")
    env = {"PATH": str(Path(sys.executable).parent), "PYTHONPATH": str(root)}
    return subprocess.run([exe, "--no-cache", str(root / "pyproject.toml")], cwd=root, env=env,
                          capture_output=True, text=True, timeout=300)


def test_import_contracts_are_kept():
    r = _lint(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout


def test_import_contracts_see_an_upward_import(tmp_path):
    """The same contracts on a copy of the tree with one planted upward import (the tracer
    importing the suite) must break, naming it."""
    for p in PACKAGES:
        shutil.copytree(ROOT / p, tmp_path / p, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    (tmp_path / "estimators" / "planted.py").write_text("from harness.suite import run_suite\n")
    r = _lint(tmp_path)
    assert r.returncode != 0
    assert "estimators.planted" in r.stdout and "harness.suite" in r.stdout


def _graph():
    grimp = pytest.importorskip("grimp")
    sys.path.insert(0, str(ROOT))
    try:
        return grimp.build_graph(*PACKAGES, cache_dir=None)
    finally:
        sys.path.remove(str(ROOT))


def _cycles(edges: dict) -> list:
    """Groups of modules that import one another, directly or through others: the modules
    that reach themselves, grouped with every module they reach that reaches them back."""
    def reach(src):
        seen, todo = set(), [src]
        while todo:
            for w in edges.get(todo.pop(), ()):
                if w not in seen:
                    seen.add(w)
                    todo.append(w)
        return seen
    r = {m: reach(m) for m in edges}
    groups = {frozenset({m} | {w for w in r[m] if m in r.get(w, ())}) for m in edges if m in r[m]}
    return sorted(sorted(g) for g in groups)


def test_no_import_cycles():
    g = _graph()
    # a package's __init__ re-exporting its modules is not a cycle of the code's structure
    edges = {m: {x for x in g.find_modules_directly_imported_by(m) if not m.startswith(x + ".")}
             for m in g.modules}
    assert _cycles(edges) == []


def test_cycle_finder_sees_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def _hidden_imports(path: Path, root: Path = ROOT) -> list:
    """Imports of our own packages inside a ``try`` whose handler catches ImportError."""
    found = []
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if not isinstance(node, ast.Try):
            continue
        names = set()
        for h in node.handlers:
            t = h.type
            for e in (t.elts if isinstance(t, ast.Tuple) else [t]):
                if isinstance(e, ast.Name):
                    names.add(e.id)
        if not names & {"ImportError", "ModuleNotFoundError", "Exception", "BaseException"}:
            continue
        for stmt in node.body:
            for sub in ast.walk(stmt):
                mods = []
                if isinstance(sub, ast.Import):
                    mods = [a.name for a in sub.names]
                elif isinstance(sub, ast.ImportFrom):
                    mods = ["." if sub.level else (sub.module or "")]
                if any(m == "." or m.split(".")[0] in PACKAGES for m in mods):
                    found.append(f"{path.relative_to(root)}:{sub.lineno}")
    return found


def test_no_import_of_our_own_is_hidden_behind_except_import_error(tmp_path):
    hidden = [h for p in PACKAGES for f in sorted((ROOT / p).rglob("*.py")) for h in _hidden_imports(f)]
    assert hidden == []
    # and the scan sees one (what cli.py did before: a broken import silently removed a subcommand)
    bad = tmp_path / "bad.py"
    bad.write_text("try:\n    from .suite_cli import add\nexcept ImportError:\n    pass\n"
                   "try:\n    import numpy\nexcept ImportError:\n    pass\n")
    assert _hidden_imports(bad, tmp_path) == ["bad.py:2"]


KIND_COMPARISON = re.compile(r"""kind\s*(==|!=)\s*['"](reference|mitsuba|cmd|python|cycles|luxcore)['"]"""
                             r"""|kind\s+(not\s+)?in\s*[(\[{][^)]*['"](reference|mitsuba|cmd|python|cycles|luxcore)['"]"""
                             r"""|text\.startswith\(\s*['"](reference|mitsuba|cmd|python|cycles|luxcore)[:'"]""")


def _kind_comparisons(root: Path) -> list:
    out = []
    for p in PACKAGES:
        for f in sorted((root / p).rglob("*.py")):
            rel = f.relative_to(root).as_posix()
            if rel.startswith("harness/renderers/"):
                continue
            for i, line in enumerate(f.read_text().splitlines(), 1):
                if KIND_COMPARISON.search(line):
                    out.append(f"{rel}:{i}")
    return out


def test_no_code_outside_the_adapters_branches_on_a_renderer_kind(tmp_path):
    """A renderer says what it can do (its adapter's capabilities); nothing else asks what it is."""
    assert _kind_comparisons(ROOT) == []
    (tmp_path / "harness").mkdir()
    (tmp_path / "harness" / "x.py").write_text("if spec.kind == 'mitsuba':\n    pass\n")
    assert _kind_comparisons(tmp_path) == ["harness/x.py:1"]
