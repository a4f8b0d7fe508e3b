"""``furnace setup-cycles``: Blender Cycles (bpy) in an environment of its own.

bpy pins its own numpy (1.26 for Blender 5.0) while this environment's colour-science needs
numpy 2, so Cycles cannot be an extra of this package: installing bpy here would downgrade
numpy under colour-science. This command makes the separate environment the Cycles adapter
looks for (``~/.furnace-cycles`` by default; ``FURNACE_CYCLES_PYTHON`` or the option
``cycles?python=PATH`` name another).
"""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from harness.errors import FurnaceError

__all__ = ["add_commands"]


def add_commands(sub):
    sp = sub.add_parser("setup-cycles", help="install Blender Cycles (bpy) into its own environment for "
                                             "--renderer cycles",
                        description="Creates a virtual environment with bpy (Blender as a Python module) where "
                                    "the Cycles adapter finds it. bpy pins its own numpy, so it cannot share this "
                                    "environment.")
    from harness.renderers.cycles import DEFAULT_ENV
    sp.add_argument("--prefix", default=str(DEFAULT_ENV), help=f"where (default {DEFAULT_ENV})")
    sp.add_argument("--python", default=sys.executable,
                    help="the interpreter to base it on (bpy 5.0 needs Python 3.11; default: this one)")
    sp.add_argument("--upgrade", action="store_true", help="reinstall bpy even if the environment has it")
    sp.set_defaults(func=cmd_setup_cycles)


def _bpy_version(py: Path) -> str | None:
    if not py.is_file():
        return None
    r = subprocess.run([str(py), "-c", "import bpy, sys; sys.stdout.write(bpy.app.version_string)"],
                       capture_output=True, text=True, encoding="utf-8", errors="replace", timeout=300)
    return r.stdout.strip() if r.returncode == 0 else None


def _run(cmd, what: str) -> None:
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, encoding="utf-8", errors="replace")
    except OSError as e:
        raise FurnaceError(f"{what} failed: {cmd[0]}: {e.strerror}") from None
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()
        raise FurnaceError(f"{what} failed (exit {r.returncode}): {tail[-1] if tail else 'no output'}")


def cmd_setup_cycles(args) -> int:
    prefix = Path(args.prefix).expanduser().absolute()
    py = prefix / "bin" / "python"
    have = _bpy_version(py)
    if have and not args.upgrade:
        print(f"Cycles (bpy {have}) is already in {prefix}")
    else:
        t0 = time.perf_counter()
        if not py.is_file():
            _run([args.python, "-m", "venv", str(prefix)], f"creating the environment {prefix}")
        _run([str(py), "-m", "pip", "install", "-q", "--upgrade", "bpy"], f"pip install bpy into {prefix}")
        have = _bpy_version(py)
        if not have:
            raise FurnaceError(f"bpy was installed into {prefix} but does not import there")
        print(f"installed Cycles (bpy {have}) into {prefix} in {time.perf_counter() - t0:.0f} s")
    from harness.renderers.cycles import DEFAULT_ENV
    if prefix.resolve() != DEFAULT_ENV.expanduser().resolve():
        print(f"the adapter looks in {DEFAULT_ENV}; for this one: export FURNACE_CYCLES_PYTHON={py}")
    print("next: furnace validate --renderer cycles")
    return 0
