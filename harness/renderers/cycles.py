"""Blender Cycles: ``cycles[?option=value&...]``.

Cycles runs in a worker process (:mod:`harness.renderers.cycles_worker`) under an interpreter
that has ``bpy``: Blender as a Python module pins its own numpy, so it is installed into its own
environment (``python -m venv ~/.furnace-cycles && ~/.furnace-cycles/bin/pip install bpy``) and
named by ``FURNACE_CYCLES_PYTHON`` or the option ``python=PATH``; the current interpreter is used
when it can import bpy itself. One worker per adapter renders every batch; the scene is built
once per scene (meshes: a 256 x 128 UV sphere, quads, 256-gon disks; flat shading by default).

Clean settings by default -- box filter of width 1 (each sample in its own pixel), linear
"Standard" view, no adaptive sampling, no denoiser, no clamps, no glossy blur, no light threshold,
1024 bounces of every kind -- and each of Cycles' own settings as an option, so a configuration a
user renders with can be tested: ``clamp_direct``, ``clamp_indirect``, ``blur_glossy``,
``adaptive`` (+ ``adaptive_threshold``), ``denoise``, ``light_tree``, ``light_threshold``,
``max_bounces`` (and ``diffuse_bounces``, ``glossy_bounces``, ``transmission_bounces``),
``caustics_reflective``, ``caustics_refractive``, ``shading`` (flat | smooth),
``pixel_filter_type`` (BOX | GAUSSIAN | BLACKMAN_HARRIS) with ``filter_width``.
"""
from __future__ import annotations

import importlib.util
import json
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from pathlib import Path

from ..errors import FurnaceError
from ..io.exr import read_exr
from ..spec import RendererSpec
from .base import RendererError, batch_from_image

__all__ = ["CyclesRenderer", "cycles_python", "OPTIONS"]

OPTIONS = {"clamp_direct": float, "clamp_indirect": float, "blur_glossy": float, "adaptive": bool,
           "adaptive_threshold": float, "denoise": bool, "light_tree": bool, "light_threshold": float,
           "max_bounces": int, "diffuse_bounces": int, "glossy_bounces": int, "transmission_bounces": int,
           "caustics_reflective": bool, "caustics_refractive": bool, "shading": str, "pixel_filter_type": str,
           "filter_width": float, "python": str}
WORKER = Path(__file__).with_name("cycles_worker.py")
START_TIMEOUT = 120.0


def cycles_python(explicit: str | None = None) -> str:
    """The interpreter that runs Cycles: ``explicit``, ``$FURNACE_CYCLES_PYTHON``, or this one if it
    has bpy; FurnaceError saying how to get one otherwise."""
    py = explicit or os.environ.get("FURNACE_CYCLES_PYTHON")
    if py:
        if not (shutil.which(py) or Path(py).is_file()):
            raise FurnaceError(f"Cycles interpreter {py!r} not found")
        return py
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    raise FurnaceError("Cycles needs an interpreter with bpy: python -m venv ~/.furnace-cycles && "
                       "~/.furnace-cycles/bin/pip install bpy, then FURNACE_CYCLES_PYTHON=~/.furnace-cycles/bin/python "
                       "(bpy pins its own numpy, so it lives in its own environment)")


class CyclesRenderer:
    def __init__(self, spec: RendererSpec | str):
        spec = RendererSpec.parse(spec)
        self.name = spec.text
        opts = {}
        for k, v in spec.typed_options().items():
            if k not in OPTIONS:
                raise FurnaceError(f"Cycles has no option {k!r}; options: {', '.join(sorted(OPTIONS))}")
            conv = OPTIONS[k]
            if conv is bool and not isinstance(v, bool):
                raise FurnaceError(f"Cycles option {k} must be true or false, got {v!r}")
            if conv in (int, float) and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise FurnaceError(f"Cycles option {k} must be a number, got {v!r}")
            opts[k] = conv(v) if conv is not bool else v
        if opts.get("shading", "flat") not in ("flat", "smooth"):
            raise FurnaceError(f"Cycles option shading must be flat or smooth, got {opts['shading']!r}")
        if str(opts.get("pixel_filter_type", "BOX")).upper() not in ("BOX", "GAUSSIAN", "BLACKMAN_HARRIS"):
            raise FurnaceError("Cycles option pixel_filter_type must be BOX, GAUSSIAN or BLACKMAN_HARRIS")
        self.python = cycles_python(opts.pop("python", None))
        self.options = {"shading": "flat", **opts}
        self.timeout = spec.timeout
        self._proc = None
        self._dir = tempfile.mkdtemp(prefix="furnace-cycles-")
        self.version = None
        weakref.finalize(self, shutil.rmtree, self._dir, ignore_errors=True)
        self._box = [None]
        weakref.finalize(self, _stop, self._box)

    def _worker(self):
        if self._proc is None or self._proc.poll() is not None:
            self._proc = subprocess.Popen([self.python, str(WORKER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                          stderr=subprocess.DEVNULL, text=True, bufsize=1, start_new_session=True)
            self._box[0] = self._proc
            self._lines = queue.Queue()
            # a thread reads the worker's stdout (Blender prints there too) and keeps the protocol's replies
            threading.Thread(target=_pump, args=(self._proc.stdout, self._lines), daemon=True).start()
        return self._proc

    def render(self, scene, spp: int, seed: int):
        from analytic_scenes.export import scene_to_data
        p = self._worker()
        out = Path(self._dir) / f"out-{seed}-{spp}.exr"
        req = {"scene": scene_to_data(scene), "spp": int(spp), "seed": int(seed) % 2**31, "options": self.options,
               "output": str(out)}
        t0 = time.perf_counter()
        try:
            p.stdin.write(json.dumps(req) + "\n")
            p.stdin.flush()
        except BrokenPipeError:
            raise RendererError(f"{self.name}: the Cycles worker ({self.python}) exited") from None
        reply = self._reply(p, START_TIMEOUT + self.timeout if self.version is None else self.timeout, spp, seed)
        if "error" in reply:
            raise RendererError(f"{self.name}: {reply['error']}")
        self.version = reply.get("version")
        try:
            img = read_exr(out)
        except Exception as e:
            raise RendererError(f"{self.name}: Cycles wrote no readable EXR: {e}") from None
        finally:
            out.unlink(missing_ok=True)
        b = batch_from_image(img, scene, spp, seed, time.perf_counter() - t0, self.name)
        b.meta["cycles"] = self.version
        return b

    def _reply(self, p, timeout: float, spp: int, seed: int) -> dict:
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            _stop([p])
            raise RendererError(f"{self.name}: timed out after {timeout:g} s (spp {spp}, seed {seed})") from None
        if line is None:
            raise RendererError(f"{self.name}: the Cycles worker exited (status {p.wait()})")
        return json.loads(line)


def _pump(stream, lines: queue.Queue) -> None:
    try:
        for line in stream:
            if line.startswith("FURNACE-CYCLES "):
                lines.put(line[len("FURNACE-CYCLES "):])
    except ValueError:                  # (closed under us when the adapter stops the worker)
        pass
    finally:
        lines.put(None)
        stream.close()


def _stop(box) -> None:
    """End the worker: its stdin closed (it exits at end of input), killed if it does not."""
    p = box[0]
    if p is None:
        return
    try:
        p.stdin.close()
    except Exception:  # noqa: BLE001 - already closed or broken
        pass
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=10)
