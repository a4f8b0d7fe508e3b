"""LuxCoreRender: ``luxcore[?engine=path|bidir|light|bidirvm&sampler=sobol|random|metropolis&...]``.

LuxCore (``pyluxcore``, the ``[luxcore]`` extra) renders in a worker process
(:mod:`harness.renderers.luxcore_worker`, one per adapter, one render thread each: batches render
in parallel processes instead); the shapes reach it as the triangles of :mod:`analytic_scenes.mesh`
in PLY files, the same ones Cycles and ``mitsuba:path?mesh=`` get.

Engines: ``path`` (PATHCPU: unidirectional, light sampling with the power heuristic), ``bidir``
(BIDIRCPU), ``light`` (LIGHTCPU: light tracing only), ``bidirvm`` (BIDIRVMCPU: bidirectional with
vertex merging, consistent, not unbiased); samplers ``sobol``, ``random``, ``metropolis``
(Metropolis: consistent). Clean settings by default: LuxCore's filter NONE, which is the box over
one pixel for every engine (an eye sample uniform in its pixel, a light-traced splat in the pixel
it lands in; LuxCore's BOX of width 0.5 is that for eye samples but spreads a splat near a pixel
border over two pixels: docs/findings/luxcore-how-the-model-maps.md), the linear RGB film, no
clamping, no denoiser, no adaptive sampling (LuxCore's
samplers default to an adaptive strength of 0.95), path depths of 2000 vertices in
every kind (LuxCore's defaults are 6 total, 4 diffuse, 4 glossy; BIDIR's 5), Russian roulette at
LuxCore's own rule (from depth 3, survival q = clamp(mean of the sample weight's RGB, 0.5, 1);
``rr_depth``, ``rr_cap``), LuxCore's default light strategy (LOG_POWER), seed honoured. LuxCore
halts a render when its film holds more than the requested samples per pixel *on average*, tested
only when the film is updated, so no LuxCore setting halts at an exact count: the worker stops it
as soon as every pixel holds at least the requested samples (read from its SAMPLECOUNT output), and
the batch records the counts (``spp_mean``, ``spp_min``, ``spp_max``); a pixel holds one or two
more than asked for, so its mean is an average of slightly more samples (a few percent at 64 spp).

Every LuxCore render setting is an option: the named ones below, and any property written with
its LuxCore name (``path.hybridbackforward.enable=true``, ``bidirvm.alpha=0.9``), handed over
as given. What the scene model cannot express in LuxCore is skipped with the reason (Phong; a
rough conductor whose shadowing is not LuxCore's Schlick G).
"""
from __future__ import annotations

import importlib.util
import os
import sys
import time
from pathlib import Path

from analytic_scenes.mesh import SEGMENTS

from ..errors import FurnaceError
from .base import (DEPTHS, ROULETTE_DEPTH, TECHNIQUES, Adapter, Capabilities, RendererError, Variation, batch_from_image,
                   mesh_segments, typed_option, upper_choice)
from .worker import WorkerProcess

__all__ = ["LuxCoreRenderer", "ADAPTER", "ENGINES", "SAMPLERS", "luxcore_available"]

ENGINES = {"path": "PATHCPU", "bidir": "BIDIRCPU", "light": "LIGHTCPU", "bidirvm": "BIDIRVMCPU"}
SAMPLERS = {"sobol": "SOBOL", "random": "RANDOM", "metropolis": "METROPOLIS"}
LIGHT_STRATEGIES = ("LOG_POWER", "POWER", "UNIFORM", "DLS_CACHE")
FILTERS = ("NONE", "BOX", "GAUSSIAN", "MITCHELL", "MITCHELL_SS", "BLACKMANHARRIS", "SINC", "CATMULLROM")
DEPTH = 2000
"""Clean path depth (vertices, every kind): LuxCore's Sobol sampler has 21201 dimensions."""
WORKER = Path(__file__).with_name("luxcore_worker.py")
START_TIMEOUT = 120.0

OPTIONS = {"engine": str, "sampler": str, "lightstrategy": str, "rr_depth": int, "rr_cap": float, "clamp": float,
           "maxdepth": int, "light_maxdepth": int, "threads": int, "vm_lightpaths": int, "segments": int, "direct_light_sampling": bool,
           "denoise": bool, "filter": str, "filter_width": float}
"""The named options (any LuxCore property may be given by its own dotted name too)."""


def luxcore_available() -> bool:
    return importlib.util.find_spec("pyluxcore") is not None


VM_DEPTH = 64
"""BIDIRVM's default depth: it stores every vertex of every light path of a pass (16k paths x 2000
vertices took 24 GB here); 64 vertices with LuxCore's roulette (q <= 1, cap 0.5) lose at most
rho^64 of a closed furnace's paths (1e-3 at albedo 0.9)."""


def _config(opts: dict) -> dict:
    """LuxCore's render properties for the named options and the verbatim ones."""
    engine = ENGINES[opts.get("engine", "path")]
    depth = int(opts.get("maxdepth", VM_DEPTH if engine == "BIDIRVMCPU" else DEPTH))
    cfg = {"renderengine.type": engine, "sampler.type": SAMPLERS[opts.get("sampler", "sobol")],
           "native.threads.count": int(opts.get("threads", 1)),
           "film.filter.type": str(opts.get("filter", "NONE")).upper(),
           "film.filter.width": float(opts.get("filter_width", 0.5)),
           "path.pathdepth.total": depth, "path.pathdepth.diffuse": depth, "path.pathdepth.glossy": depth,
           "path.pathdepth.specular": depth, "path.maxdepth": depth,
           "light.maxdepth": int(opts.get("light_maxdepth", depth)),
           "path.russianroulette.depth": int(opts.get("rr_depth", 3)),
           "path.russianroulette.cap": float(opts.get("rr_cap", 0.5)),
           "path.clamping.variance.maxvalue": float(opts.get("clamp", 0.0)),
           # (BIDIRCPU and BIDIRVMCPU read their clamp from another property: bidircpu.cpp)
           "path.clamping.radiance.maxvalue": float(opts.get("clamp", 0.0)),
           # no adaptive sampling (LuxCore's default strength 0.95 spends samples where its own noise
           # estimate says, from the same samples)
           "sampler.sobol.adaptive.strength": 0.0, "sampler.random.adaptive.strength": 0.0}
    if engine == "BIDIRVMCPU":
        cfg["bidirvm.lightpath.count"] = int(opts.get("vm_lightpaths", 1024))   # (LuxCore's 16384: 113 spp a pass at 12x12)
    if "lightstrategy" in opts:
        cfg["lightstrategy.type"] = opts["lightstrategy"]
    if opts.get("denoise"):
        cfg["film.imagepipelines.0.0.type"] = "INTEL_OIDN"
    cfg.update({k: v for k, v in opts.items() if "." in k})
    return cfg


class LuxCoreRenderer:
    def __init__(self, spec):
        self.name = spec.text
        opts = {}
        for k, v in spec.typed_options().items():
            if "." in k:                               # a LuxCore property by its own name
                opts[k] = v
                continue
            if k not in OPTIONS:
                raise FurnaceError(f"LuxCore has no option {k!r}; options: {', '.join(sorted(OPTIONS))}, or any LuxCore "
                                   "render property by its dotted name (path.russianroulette.depth=5)")
            opts[k] = typed_option("LuxCore", k, v, OPTIONS[k])
        if opts.get("engine", "path") not in ENGINES:
            raise FurnaceError(f"LuxCore engine must be one of {', '.join(ENGINES)}, got {opts['engine']!r}")
        if opts.get("sampler", "sobol") not in SAMPLERS:
            raise FurnaceError(f"LuxCore sampler must be one of {', '.join(SAMPLERS)}, got {opts['sampler']!r}")
        for key, choices in (("lightstrategy", LIGHT_STRATEGIES), ("filter", FILTERS)):
            if key in opts:
                opts[key] = upper_choice("LuxCore", key, opts[key], choices)
        if opts.get("maxdepth", DEPTH) < 1 or opts.get("maxdepth", DEPTH) > DEPTH:
            raise FurnaceError(f"LuxCore option maxdepth must be in [1, {DEPTH}], got {opts['maxdepth']!r}")
        segments = mesh_segments("LuxCore", opts, SEGMENTS)
        if not luxcore_available():
            raise FurnaceError("LuxCore needs pyluxcore: pip install -e '.[luxcore]'")
        self.segments = segments
        self.dls = opts.pop("direct_light_sampling", None)
        self.config = _config(opts)
        self.timeout = spec.timeout
        self.version = None
        self.worker = WorkerProcess([sys.executable, str(WORKER)], "FURNACE-LUXCORE ", "the LuxCore worker", self.name,
                                    "furnace-luxcore-")

    def render(self, scene, spp: int, seed: int):
        from analytic_scenes.export import scene_to_data
        import numpy as np
        out = Path(self.worker.folder) / f"out-{os.getpid()}-{seed}-{spp}.npz"
        materials = {}
        if self.dls is not None:
            materials["emission.directlightsampling.type"] = "ENABLED" if self.dls else "DISABLED"
        req = {"scene": scene_to_data(scene), "meshes": self.worker.meshes(scene, self.segments), "spp": int(spp),
               "seed": int(seed) % 2**31, "config": self.config, "materials": materials, "output": str(out)}
        t0 = time.perf_counter()
        reply = self.worker.request(req, START_TIMEOUT + self.timeout if self.version is None else self.timeout,
                                    f"spp {spp}, seed {seed % 2**31}")
        self.version = reply.get("version")
        try:
            with np.load(out) as z:
                rgb, count = z["rgb"], z["count"]
        except Exception as e:  # noqa: BLE001 - a missing or damaged file is the worker's failure
            raise RendererError(f"{self.name}: LuxCore wrote no readable film: {e}") from None
        finally:
            out.unlink(missing_ok=True)
        if not reply.get("light_tracing") and count.min() < spp:
            raise RendererError(f"{self.name}: LuxCore stopped with {int(count.min())} samples in a pixel, fewer than "
                                f"the {spp} asked for")
        meta = {"luxcore": self.version, "spp_mean": reply["spp_mean"], "spp_min": reply["spp_min"],
                "spp_max": reply["spp_max"], "engine": self.config["renderengine.type"],
                "sampler": self.config["sampler.type"]}
        return batch_from_image(rgb, scene, spp, seed, time.perf_counter() - t0, self.name, meta=meta)


def luxcore_skip(scene, spec) -> str:
    """What the LuxCore adapter cannot build faithfully, or an engine cannot reach."""
    def leaves(m):
        return [x for c in m.components for x in leaves(c)] if m.kind == "mixture" else [m]
    ms = [x for o in scene.objects for x in leaves(o.material)]
    if any(m.kind == "phong" for m in ms):
        return "LuxCore has no Phong BSDF"
    rough = [m for m in ms if m.kind == "roughconductor" and m.shadowing != "schlick"]
    if rough:
        return (f"LuxCore's metal2 has Schlick's shadowing G, this scene's GGX the {rough[0].shadowing} Smith one "
                "(schlick-furnace is the same test in LuxCore's convention)")
    engine = spec.option("engine", "path")
    if engine == "light":
        from estimators.theory import has_delta
        if has_delta(scene):
            return "a light tracer cannot connect to a pinhole camera through a delta lobe the camera sees"
    return ""


class LuxCoreAdapter(Adapter):
    kind = "luxcore"
    title = "LuxCore"
    written = "luxcore[?engine=..&sampler=..&key=value...]"
    usage = "luxcore"
    run_options = ("timeout",)
    capabilities = Capabilities(moments=False, audit=False, independent_pixels=True, parallel=True,
                                reproducible="probed", pixel_filters="any", cost="measured", geometry="triangles")

    def make(self, spec):
        return LuxCoreRenderer(spec)

    def expressible(self, scene, spec) -> str:
        return luxcore_skip(scene, spec)

    def triangles(self, spec) -> int:
        return int(spec.option("segments", SEGMENTS))

    def answer(self, spec) -> str:
        """LuxCore's light tracer connects surface hits to the camera, never an emitter's own points
        (pathtracer.cpp: RenderLightSample): it draws the answer less the directly seen emission."""
        return "indirect" if spec.option("engine", "path") == "light" else "all"

    def consistent(self, spec) -> str:
        """Why the renderer's estimator is consistent rather than unbiased ('' if it is unbiased)."""
        if spec.option("engine", "path") == "bidirvm":
            return "vertex merging (a photon-mapping kernel whose radius shrinks with the passes)"
        if spec.option("sampler", "sobol") == "metropolis":
            return "Metropolis sampling (a start-up bias and a normalisation estimated from its own samples)"
        return ""

    def vary(self, axis: str, spec, ctx):
        if axis in ("depth", "roulette") and spec.option("engine", "path") == "bidir":
            return ("BIDIR's path.maxdepth and light.maxdepth bound its two subpaths, not the path they join "
                    "into, so no truncated closed form judges a BIDIR depth (its roulette alone: validate "
                    "'luxcore?engine=bidir&rr_depth=2000&maxdepth=30' against the whole answer)")
        if axis == "depth" and spec.option("engine", "path") == "path":
            # LuxCore's depth d counts path segments, as furnace's does, except that the first vertex
            # always samples the lights (pathtracer.cpp: "if (lastPathVertex && !firstPathVertex)
            # break"): its max depth 1 is furnace's 2, so the axis starts at 2
            return [Variation(f"max_depth {d}", spec.with_options(maxdepth=d), f"max_depth {d}", d, d)
                    for d in DEPTHS if d >= 2]
        if axis == "roulette" and spec.option("engine", "path") == "path":
            d = ROULETTE_DEPTH
            return [Variation(f"Russian roulette from depth 1 at max_depth {d}", spec.with_options(maxdepth=d, rr_depth=1),
                              f"RR on, max_depth {d}", "on", d),
                    Variation(f"no Russian roulette at max_depth {d}", spec.with_options(maxdepth=d, rr_depth=DEPTH),
                              f"RR off, max_depth {d}", "off", d)]
        if axis == "technique":
            # direct light sampling of the emitters on (MIS with BSDF sampling) and off (BSDF sampling alone)
            if not any(o.emitter is not None for o in ctx.scene.objects):
                return ("LuxCore always samples an environment and point lights directly: only emitting triangles "
                        "have a switch (their material's emission.directlightsampling.type)")
            two = {"maxdepth": 2} if ctx.truncatable else {}
            at = " at max_depth 2" if two else ""
            return [Variation(TECHNIQUES["bsdf"] + at, spec.with_options(direct_light_sampling="false", **two),
                              TECHNIQUES["bsdf"], "bsdf", two.get("maxdepth")),
                    Variation(TECHNIQUES["mis"] + at, spec.with_options(direct_light_sampling="true", **two),
                              TECHNIQUES["mis"], "mis", two.get("maxdepth"))]
        if axis == "light-selection" and ctx.lights >= 2:
            return [Variation(f"lights: LuxCore's {s.lower()} strategy", spec.with_options(lightstrategy=s),
                              f"lightstrategy {s.lower()}", {"UNIFORM": "uniform", "POWER": "power"}.get(s, s.lower()))
                    for s in ("UNIFORM", "POWER", "LOG_POWER")]
        if axis == "sampler":
            return [Variation(f"sampler {s}", spec.with_options(sampler=s), f"sampler {s}", s.upper())
                    for s in ("sobol", "random")]
        if axis == "engine":
            return [Variation(f"engine {e}", spec.with_options(engine=e), f"engine {e}", e) for e in ("path", "bidir")]
        return super().vary(axis, spec, ctx)


ADAPTER = LuxCoreAdapter()
