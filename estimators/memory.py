"""The C allocator's thresholds in furnace's processes: freed arrays are reused, not returned
to the operating system and faulted in again.

A NumPy tracer allocates and frees arrays of 0.1-13 MB many times a render: every
temporary row of a pool of 2^15 paths, the pool itself at each admission and
compaction, the per-pixel sums and the output images. glibc's ``malloc`` serves
blocks above its mmap threshold (128 KB, raised by its own rule to the size of
the largest block freed) with fresh pages from the operating system, and gives
the top of its heap back once more than twice that is free there. Either way the
next array of that size is new memory, and each of its 4 KB pages costs a page
fault on first touch. Measured on 256 x 256 x 16 spp renders of the benchmark's
scenes (``mis-power``), 2026-12-24: one process, the median over three processes
of each one's median of 7 renders; and two processes side by side, the median of
9 paired rounds (``benchmarks/bench_throughput.py``'s setting):

| scene, dtype | page faults a render | ms a render, left alone -> raised | two processes, raised / left alone |
|---|---|---|---|
| closed furnace, float32 | 2924 -> 19 | 152.2 -> 143.2 | 1.00x |
| closed furnace, float64 | 5796-6234 -> 0-1 | 236.0 -> 224.6 | 1.03x |
| plane under a sphere light, float32 | 5687 -> 1 | 59.8 -> 47.5 | 1.15x |
| plane under a sphere light, float64 | 4080-4299 -> 0 | 79.4 -> 68.6 | 1.14x |

(2-3 microseconds a fault in this project's virtual machine.)

So the ``furnace`` command and its local pool's workers (``furnace.cli``, the
initializer ``harness.runner.default_signals``; Dask's workers are left as they
are) call :func:`keep_freed_memory`, which raises
glibc's mmap threshold to ``MMAP_THRESHOLD`` (blocks below it come from the heap
and are reused) and its trim threshold to ``TRIM_THRESHOLD`` (up to that much free
memory stays with the process). It is a setting of the whole process, as an
allocator's cache is (Mitsuba's Dr.Jit keeps one of its own), so importing the
tracer does not make it: a program that renders with the tracer from Python keeps
its allocator as it is unless it calls this function (the throughput benchmark's
workers call it, as furnace's own processes do). It changes where arrays live,
never what is computed: renders are bit for bit the same with it and without it
(``tests/estimators/test_memory.py``). It does nothing off glibc, and
``FURNACE_MALLOC=system`` in the environment declines it.
"""
from __future__ import annotations

import ctypes
import os
import sys
import threading

__all__ = ["keep_freed_memory", "MMAP_THRESHOLD", "TRIM_THRESHOLD", "ENV"]

MMAP_THRESHOLD = 32 << 20
"""Blocks below this many bytes come from the heap (glibc's ``M_MMAP_THRESHOLD``); the
tracer's largest arrays, a window's output (2^19 paths: 2 MB for one float32 row, 13 MB for three
float64 ones) and a 256 x 256 image's sums and moments (5 MB), are below it."""

TRIM_THRESHOLD = 128 << 20
"""Free memory at the top of the heap kept before any is returned (``M_TRIM_THRESHOLD``)."""

ENV = "FURNACE_MALLOC"
"""``FURNACE_MALLOC=system``: leave the C allocator's settings alone."""

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3          # glibc's malloc.h
_lock = threading.Lock()
_state: str | None = None


def keep_freed_memory() -> str:
    """Raises glibc's mmap and trim thresholds once per process; returns what was done:
    ``"raised"``, ``"system"`` (``FURNACE_MALLOC=system``) or ``"unavailable"`` (not glibc)."""
    global _state
    if _state is not None:
        return _state
    with _lock:
        if _state is None:
            _state = _apply()
    return _state


def _apply() -> str:
    if os.environ.get(ENV, "").strip().lower() == "system":
        return "system"
    if not sys.platform.startswith("linux"):
        return "unavailable"
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return "unavailable"
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    return "raised" if ok else "unavailable"
