"""What an adapter starts outside this process ends when this process ends, however it ends.

A ``cmd:`` renderer runs in its own process group (a timeout kills all it started) and writes
into a temporary folder; the Cycles worker is a process of its own. When furnace ends normally
the adapter cleans up; when it is killed (SIGKILL: no Python runs) nothing would. A
:class:`Guard` is a small process of its own session that holds the read end of a pipe whose
write end only this process has: when this process ends, the pipe closes, and the guard kills
the process groups it was told of and removes the folders, then exits. Linux's parent-death
signal (:func:`die_with_parent`) ends a direct child too; the guard covers what that child
started and the files.
"""
from __future__ import annotations

import atexit
import os
import signal
import subprocess
import sys
import threading

__all__ = ["Guard", "guard", "die_with_parent"]

_GUARD = r"""
import os, shutil, signal, sys
groups, folders = set(), set()
for line in sys.stdin:
    op, _, arg = line.rstrip("\n").partition(" ")
    if op == "group":
        groups.add(int(arg))
    elif op == "ended":
        groups.discard(int(arg))
    elif op == "folder":
        folders.add(arg)
    elif op == "removed":
        folders.discard(arg)
for g in groups:
    try:
        os.killpg(g, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
for f in folders:
    shutil.rmtree(f, ignore_errors=True)
"""


def die_with_parent() -> None:
    """In a child before exec (``preexec_fn``): ask Linux for SIGKILL when the process that started
    it dies. Nothing elsewhere."""
    if sys.platform.startswith("linux"):
        import ctypes
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


class Guard:
    """The guard process of this process (one per process, started on first use)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._proc = None
        self._pid = None

    def _send(self, line: str) -> None:
        with self._lock:
            if self._proc is None or self._pid != os.getpid() or self._proc.poll() is not None:
                # (a forked pool worker starts its own: the parent's pipe is the parent's)
                self._proc = subprocess.Popen([sys.executable, "-c", _GUARD], stdin=subprocess.PIPE,
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                              start_new_session=True, close_fds=True)
                self._pid = os.getpid()
                atexit.register(self.close)
            try:
                self._proc.stdin.write((line + "\n").encode())
                self._proc.stdin.flush()
            except (BrokenPipeError, OSError):
                pass

    def close(self) -> None:
        """At this process's normal end: the guard does its work now (what is left was ours)."""
        with self._lock:
            p, self._proc = self._proc, None
        if p is None or self._pid != os.getpid():
            return
        try:
            p.stdin.close()
            p.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            p.kill()

    def group(self, pgid: int) -> None:
        """Kill this process group if this process ends first."""
        self._send(f"group {int(pgid)}")

    def ended(self, pgid: int) -> None:
        self._send(f"ended {int(pgid)}")

    def folder(self, path) -> None:
        """Remove this folder if this process ends first."""
        self._send(f"folder {os.fspath(path)}")

    def removed(self, path) -> None:
        self._send(f"removed {os.fspath(path)}")


guard = Guard()
"""This process's guard."""
