"""Blender Cycles: ``cycles[?option=value&...]``.

Cycles runs in a worker process (:mod:`harness.renderers.cycles_worker`) under an interpreter
that has ``bpy``: Blender as a Python module pins its own numpy, so it is installed into its own
environment (``furnace setup-cycles`` makes ``~/.furnace-cycles``, where the adapter looks last)
or named by ``FURNACE_CYCLES_PYTHON`` or the option ``python=PATH``; the current interpreter is used
when it can import bpy itself. One worker per adapter renders every batch; the scene is built
once per scene from the triangles of :mod:`analytic_scenes.mesh` (a UV sphere of ``segments``
around, default 256, and half as many rings; ``segments``-gon disks; two triangles per
rectangle; flat shading by default), handed over as PLY files, the same files a second renderer
renders in a two-sample comparison (``--against mitsuba`` gives Mitsuba ``mesh=segments``).

Clean settings by default -- box filter of width 1 (each sample in its own pixel), linear
"Standard" view, no adaptive sampling, no denoiser, no clamps, no glossy blur, no light threshold,
1024 bounces of every kind -- and each of Cycles' own settings as an option, so a configuration a
user renders with can be tested: ``clamp_direct``, ``clamp_indirect``, ``blur_glossy``,
``adaptive`` (+ ``adaptive_threshold``), ``denoise``, ``light_tree``, ``light_threshold``,
``max_bounces`` (and ``diffuse_bounces``, ``glossy_bounces``, ``transmission_bounces``),
``caustics_reflective``, ``caustics_refractive``, ``shading`` (flat | smooth),
``pixel_filter_type`` (BOX | GAUSSIAN | BLACKMAN_HARRIS) with ``filter_width``,
``sampling_pattern`` (TABULATED_SOBOL, what a new scene of bpy 5.0 has, and set so here;
BLUE_NOISE; AUTOMATIC), ``glossy_distribution`` (GGX, the default here and the scene model's
single-scattering lobe; MULTI_GGX, Blender's default for a new Glossy node, adds the energy of
multiple scattering and so is a different BSDF; BECKMANN; ASHIKHMIN_SHIRLEY), ``segments`` (of
the meshes, default 256).

GGX is built as Cycles defines it (alpha = roughness^2, height-correlated Smith G): scenes whose
GGX declares the separable G (Mitsuba's) are skipped with the reason. Point lights are Blender
point lights of radius 0 whose power is 4 pi times the intensity (Cycles: I = power / (4 pi)).

``ADAPTER`` declares what Cycles is to furnace: images only, independent pixels with its box
filter, one batch at a time, reproducibility probed, any pixel filter (declared), shapes as
triangles (a two-sample comparison gives the second renderer the same ones), what it cannot
build (Phong; a GGX with the separable G), and how ``furnace diagnose`` varies it: path depth as
``max_bounces``, light selection as its light tree on and off, the sample pattern.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import sys
import time
from pathlib import Path

from analytic_scenes.mesh import SEGMENTS

from ..errors import FurnaceError
from ..io.exr import read_exr
from .worker import WorkerProcess
from .base import (DEPTHS, PICKS, Adapter, Capabilities, RendererError, Variation, batch_from_image, mesh_segments,
                   typed_option, upper_choice)

__all__ = ["CyclesRenderer", "ADAPTER", "cycles_python", "OPTIONS"]

OPTIONS = {"clamp_direct": float, "clamp_indirect": float, "blur_glossy": float, "adaptive": bool,
           "adaptive_threshold": float, "denoise": bool, "light_tree": bool, "light_threshold": float,
           "max_bounces": int, "diffuse_bounces": int, "glossy_bounces": int, "transmission_bounces": int,
           "caustics_reflective": bool, "caustics_refractive": bool, "shading": str, "pixel_filter_type": str,
           "filter_width": float, "glossy_distribution": str, "segments": int, "sampling_pattern": str,
           "python": str}
GLOSSY_DISTRIBUTIONS = ("GGX", "MULTI_GGX", "BECKMANN", "ASHIKHMIN_SHIRLEY")
SAMPLING_PATTERNS = ("TABULATED_SOBOL", "BLUE_NOISE", "AUTOMATIC")
WORKER = Path(__file__).with_name("cycles_worker.py")
START_TIMEOUT = 120.0


DEFAULT_ENV = Path("~/.furnace-cycles")
"""Where ``furnace setup-cycles`` puts bpy's environment, and where the adapter looks last."""


def cycles_python(explicit: str | None = None) -> str:
    """The interpreter that runs Cycles: ``explicit``, ``$FURNACE_CYCLES_PYTHON``, this one if it
    has bpy, or the one ``furnace setup-cycles`` made; FurnaceError saying how to get one otherwise."""
    py = explicit or os.environ.get("FURNACE_CYCLES_PYTHON")
    if py:
        if not (shutil.which(py) or Path(py).is_file()):
            raise FurnaceError(f"Cycles interpreter {py!r} not found")
        return py
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    made = DEFAULT_ENV.expanduser() / "bin" / "python"
    if made.is_file():
        return str(made)
    raise FurnaceError("Cycles needs an interpreter with bpy: run furnace setup-cycles (a separate environment, "
                       "since bpy pins its own numpy), or set FURNACE_CYCLES_PYTHON to one")


class CyclesRenderer:
    def __init__(self, spec):
        self.name = spec.text
        opts = {}
        for k, v in spec.typed_options().items():
            if k not in OPTIONS:
                raise FurnaceError(f"Cycles has no option {k!r}; options: {', '.join(sorted(OPTIONS))}")
            opts[k] = typed_option("Cycles", k, v, OPTIONS[k])
        if opts.get("shading", "flat") not in ("flat", "smooth"):
            raise FurnaceError(f"Cycles option shading must be flat or smooth, got {opts['shading']!r}")
        if str(opts.get("pixel_filter_type", "BOX")).upper() not in ("BOX", "GAUSSIAN", "BLACKMAN_HARRIS"):
            raise FurnaceError("Cycles option pixel_filter_type must be BOX, GAUSSIAN or BLACKMAN_HARRIS")
        for key, choices in (("glossy_distribution", GLOSSY_DISTRIBUTIONS), ("sampling_pattern", SAMPLING_PATTERNS)):
            if key in opts:
                opts[key] = upper_choice("Cycles", f"option {key}", opts[key], choices)
        self.segments = mesh_segments("Cycles", opts, SEGMENTS)
        self.python = cycles_python(opts.pop("python", None))
        self.options = {"shading": "flat", **opts}
        self.timeout = spec.timeout
        self.version = None
        # (Blender prints on the worker's stdout too: the protocol's replies carry the marker)
        self.worker = WorkerProcess([self.python, str(WORKER)], "FURNACE-CYCLES ", f"the Cycles worker ({self.python})",
                                    self.name, "furnace-cycles-")

    def render(self, scene, spp: int, seed: int):
        from analytic_scenes.export import scene_to_data
        out = Path(self.worker.folder) / f"out-{seed}-{spp}.exr"
        req = {"scene": scene_to_data(scene), "meshes": self.worker.meshes(scene, self.segments), "spp": int(spp),
               "seed": int(seed) % 2**31, "options": self.options, "output": str(out)}
        t0 = time.perf_counter()
        reply = self.worker.request(req, START_TIMEOUT + self.timeout if self.version is None else self.timeout,
                                    f"spp {spp}, seed {seed}")
        self.version = reply.get("version")
        try:
            img = read_exr(out, native=True)
        except Exception as e:
            raise RendererError(f"{self.name}: Cycles wrote no readable EXR: {e}") from None
        finally:
            out.unlink(missing_ok=True)
        b = batch_from_image(img, scene, spp, seed, time.perf_counter() - t0, self.name)
        b.meta["cycles"] = self.version
        return b


def cycles_skip(scene) -> str:
    """What the Cycles adapter cannot build faithfully."""
    def leaves(m):
        return [x for c in m.components for x in leaves(c)] if m.kind == "mixture" else [m]
    ms = [x for o in scene.objects for x in leaves(o.material)]
    if any(m.kind == "phong" for m in ms):
        return "Cycles has no Phong BSDF"
    if any(m.kind == "roughconductor" and m.shadowing != "correlated" for m in ms):
        return ("Cycles' GGX has the height-correlated Smith G, this scene's the separable one "
                "(ggx-correlated-furnace is the same test in Cycles' convention)")
    return ""


class CyclesAdapter(Adapter):
    kind = "cycles"
    title = "Cycles"
    written = "cycles[?key=value&...]"
    usage = "cycles"
    capabilities = Capabilities(moments=False, audit=False, independent_pixels=True, parallel=False,
                                reproducible="probed", pixel_filters="any", cost="measured", geometry="triangles")
    run_options = ("timeout",)

    def make(self, spec):
        return CyclesRenderer(spec)

    def expressible(self, scene, spec) -> str:
        return cycles_skip(scene)

    def triangles(self, spec) -> int:
        return int(spec.option("segments", SEGMENTS))

    def vary(self, axis: str, spec, ctx):
        if axis == "depth":
            # Cycles counts bounces after the first hit, with light sampled there: max_bounces b is a
            # path of b + 2 vertices (b = 0: direct lighting); one vertex has no Cycles setting
            return [Variation(f"max_depth {d} (max_bounces {d - 2})", spec.with_options(max_bounces=d - 2),
                              f"max_depth {d}", d, d) for d in DEPTHS if d >= 2]
        if axis == "light-selection":
            # every emitting triangle is a light to Cycles: its light tree (on by default) picks one by
            # the shading point's view of the tree's nodes, without it by power
            out = []
            for on in (True, False):
                name = "tree" if on else "power"
                out.append(Variation(f"lights: {PICKS[name]}", spec.with_options(light_tree=str(on).lower()),
                                     f"light_tree {str(on).lower()}", name))
            return out
        if axis == "sampler":
            return [Variation(f"sample pattern {p.lower()}", spec.with_options(sampling_pattern=p), f"pattern {p.lower()}", p)
                    for p in ("TABULATED_SOBOL", "BLUE_NOISE")]
        return super().vary(axis, spec, ctx)


ADAPTER = CyclesAdapter()
