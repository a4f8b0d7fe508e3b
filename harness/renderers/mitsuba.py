"""Mitsuba 3 behind the renderer protocol.

Variant choice: ``llvm_ad_rgb`` is preferred, ``scalar_rgb`` is the fallback,
and the batch says which ran. drjit *aborts the process* (not an exception)
when it loads a libLLVM it cannot drive (Debian's default libLLVM 15 dies on
the first kernel), so a candidate library is first tried in a subprocess that
renders a tiny scene; only a library that survives is pinned with
``DRJIT_LIBLLVM_PATH`` before drjit is imported here. The probe's answer is
cached for the process.

Scenes are exported with the renderer's declared pixel filter (``--pixel-filter``;
the box by default, since Mitsuba's own default Gaussian correlates neighbouring
pixels) and ``fov_axis = y``. ``mesh=SEGMENTS`` hands spheres and disks over as the
triangles of :mod:`analytic_scenes.mesh` (what Cycles renders).

``ADAPTER`` declares what Mitsuba can do: images only (its ``moment`` integrator
gives second moments in XYZ, not per RGB channel), independent pixels with the box,
one batch at a time (its LLVM backend threads by itself), reproducibility probed,
any pixel filter its ``rfilter`` has, the scenes its exporter and integrators cannot
express, and how ``furnace diagnose`` varies it (path depth and roulette in ``path``,
the techniques in ``direct``).
"""
from __future__ import annotations

import glob
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import weakref
from functools import lru_cache

import numpy as np

from estimators.theory import finite_variance, has_delta, single_bounce

from ..batch import Batch
from ..errors import FurnaceError
from .base import DEPTHS, ROULETTE_DEPTH, TECHNIQUES, Adapter, Capabilities, RendererError, Variation, batch_from_image

__all__ = ["MitsubaRenderer", "ADAPTER", "resolve_variant", "probe_llvm", "INTEGRATORS"]

LLVM_CANDIDATES = (
    "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1",
    "/usr/lib/x86_64-linux-gnu/libLLVM-19.so",
    "/usr/lib/aarch64-linux-gnu/libLLVM.so.19.1",
    "/usr/lib/llvm-19/lib/libLLVM.so.19.1",
)

_PROBE = r"""
import mitsuba as mi
mi.set_variant('llvm_ad_rgb')
s = mi.load_dict({'type': 'scene', 'integrator': {'type': 'path'},
                  'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 4, 'height': 4}},
                  'e': {'type': 'constant'}})
import numpy as np
print(float(np.array(mi.render(s, spp=4)).mean()))
"""


def _llvm_candidates() -> list[str]:
    out = []
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env:
        out.append(env)
    out += [p for p in LLVM_CANDIDATES if os.path.exists(p)]
    found = glob.glob("/usr/lib/*/libLLVM*.so*") + glob.glob("/usr/lib/llvm-*/lib/libLLVM*.so*")

    def ver(p):
        m = re.search(r"LLVM[-.]?(?:so\.)?(\d+)", os.path.basename(p))
        return int(m.group(1)) if m else 0
    out += sorted((p for p in found if ver(p) >= 16), key=ver, reverse=True)
    return list(dict.fromkeys(out))


@lru_cache(maxsize=1)
def probe_llvm() -> tuple[str | None, str]:
    """(working libLLVM path or None, explanation)."""
    tried = []
    for path in _llvm_candidates():
        env = dict(os.environ, DRJIT_LIBLLVM_PATH=path)
        try:
            r = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, encoding="utf-8",
                               errors="replace", timeout=180)
        except subprocess.TimeoutExpired:
            tried.append(f"{path}: probe timed out")
            continue
        if r.returncode == 0:
            return path, f"llvm_ad_rgb works with {path}"
        last = (r.stderr.strip().splitlines() or ["?"])[-1][:120]
        tried.append(f"{path}: exit {r.returncode} ({last})")
    return None, "no usable libLLVM (" + ("; ".join(tried) if tried else "none found; apt-get install libllvm19") + ")"


@lru_cache(maxsize=1)
def _mitsuba(variant: str):
    """Import Mitsuba with ``variant`` ('auto' prefers LLVM). Returns (mi, variant, note)."""
    note = ""
    if variant in ("auto", "llvm_ad_rgb"):
        path, note = probe_llvm()
        if path is not None:
            os.environ["DRJIT_LIBLLVM_PATH"] = path
            chosen = "llvm_ad_rgb"
        elif variant == "llvm_ad_rgb":
            raise FurnaceError(f"Mitsuba variant llvm_ad_rgb unavailable: {note}")
        else:
            chosen = "scalar_rgb"
    else:
        chosen = variant
    try:
        import mitsuba as mi
    except ImportError as e:
        raise FurnaceError(f"Mitsuba is not installed ({e}); pip install mitsuba") from None
    if chosen not in mi.variants():
        raise FurnaceError(f"Mitsuba variant {chosen!r} is not available; have {', '.join(mi.variants())}")
    try:
        mi.set_variant(chosen)
    except Exception as e:  # e.g. ImportError for a too-old libLLVM
        if variant == "auto" and chosen != "scalar_rgb":
            mi.set_variant("scalar_rgb")
            chosen, note = "scalar_rgb", f"{note}; llvm_ad_rgb failed to load ({e})"
        else:
            raise FurnaceError(f"Mitsuba variant {chosen!r} failed to load: {e}") from None
    return mi, chosen, note


def resolve_variant(request: str = "auto") -> tuple[str, str]:
    """The Mitsuba variant that ``request`` ('auto', 'llvm_ad_rgb', 'scalar_rgb') loads, and why."""
    _, variant, note = _mitsuba(request)
    return variant, note


INTEGRATORS = ("path", "direct", "ptracer")


class MitsubaRenderer:
    """``mitsuba[:integrator][?variant=auto|llvm_ad_rgb|scalar_rgb&max_depth=..&rr_depth=..
    &emitter_samples=..&bsdf_samples=..&mesh=SEGMENTS]``; ``mesh``: spheres and disks as the triangles
    of :mod:`analytic_scenes.mesh` (what Cycles renders), for a two-sample comparison on one geometry."""

    def __init__(self, integrator: str = "path", *, variant: str = "auto", spec: str | None = None,
                 pixel_filter: str = "box", mesh: int | None = None, **params):
        if integrator not in INTEGRATORS:
            raise FurnaceError(f"Mitsuba integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        if variant not in ("auto", "llvm_ad_rgb", "scalar_rgb"):
            raise FurnaceError(f"Mitsuba variant must be auto, llvm_ad_rgb or scalar_rgb, got {variant!r}")
        allowed = {"path": {"max_depth", "rr_depth", "hide_emitters"},
                   "direct": {"emitter_samples", "bsdf_samples", "shading_samples", "hide_emitters"},
                   "ptracer": {"max_depth", "rr_depth", "hide_emitters", "samples_per_pass"}}[integrator]
        bad = set(params) - allowed
        if bad:
            raise FurnaceError(f"Mitsuba '{integrator}' integrator has no option(s) {sorted(bad)}; "
                               f"allowed: {sorted(allowed)}")
        self.integrator = integrator
        self.params = params
        self.variant_request = variant
        self.name = spec or f"mitsuba:{integrator}"
        from analytic_scenes.export import UnsupportedExport, mitsuba_rfilter
        try:
            mitsuba_rfilter(pixel_filter)
        except UnsupportedExport as e:
            raise FurnaceError(str(e)) from None
        self.pixel_filter = pixel_filter
        if mesh is not None and (isinstance(mesh, bool) or not isinstance(mesh, int) or mesh < 8 or mesh % 2):
            raise FurnaceError(f"Mitsuba option mesh must be an even number of segments >= 8, got {mesh!r}")
        self.mesh = mesh
        self._mesh_dir = None
        self._scenes: dict = {}
        self.variant = None
        self.note = ""

    @classmethod
    def from_spec(cls, spec):
        """Built from a ``mitsuba[:integrator][?options]`` RendererSpec."""
        opts = spec.typed_options()
        variant = opts.pop("variant", "auto")
        return cls(spec.name, variant=variant, spec=spec.text, pixel_filter=spec.pixel_filter, **opts)

    def integrator_dict(self) -> dict:
        d = {"type": self.integrator}
        if self.integrator in ("path", "ptracer"):
            d["max_depth"] = -1
        d.update({k: v for k, v in self.params.items()})
        return d

    def _meshes(self, scene) -> list | None:
        """With ``mesh=SEGMENTS``: spheres and disks as the triangles of analytic_scenes.mesh (the
        geometry Cycles renders at that many segments), written as PLY files for Mitsuba to load;
        rectangles stay Mitsuba's own (exact either way)."""
        if self.mesh is None:
            return None
        from analytic_scenes.mesh import write_scene
        from analytic_scenes.model import Rectangle
        if self._mesh_dir is None:
            self._mesh_dir = tempfile.mkdtemp(prefix="furnace-mitsuba-mesh-")
            weakref.finalize(self, shutil.rmtree, self._mesh_dir, ignore_errors=True)
        return write_scene(scene, self._mesh_dir, self.mesh, exact=(Rectangle,))

    def _scene(self, scene):
        key = hash(scene)
        if key not in self._scenes:
            mi, self.variant, self.note = _mitsuba(self.variant_request)
            from analytic_scenes.export import UnsupportedExport, to_mitsuba_dict
            try:
                self._scenes[key] = mi.load_dict(to_mitsuba_dict(scene, integrator=self.integrator_dict(),
                                                                 pixel_filter=self.pixel_filter,
                                                                 meshes=self._meshes(scene)))
            except UnsupportedExport as e:
                raise RendererError(f"{self.name}: {e}") from None
            except Exception as e:
                raise RendererError(f"{self.name}: Mitsuba refused the exported scene: {e}") from None
        return self._scenes[key]

    def render(self, scene, spp: int, seed: int) -> Batch:
        mscene = self._scene(scene)
        mi, _, _ = _mitsuba(self.variant_request)
        t0 = time.perf_counter()
        try:
            img = np.array(mi.render(mscene, spp=int(spp), seed=int(seed) % 2**32))   # (float32: its precision is kept)
        except Exception as e:
            raise RendererError(f"{self.name} failed to render: {e}") from None
        dt = time.perf_counter() - t0
        return batch_from_image(img[..., :3] if img.ndim == 3 else img, scene, spp, seed, dt, self.name,
                                meta={"mitsuba_variant": self.variant, "mitsuba_note": self.note,
                                      "mitsuba_version": mi.__version__})


class MitsubaAdapter(Adapter):
    kind = "mitsuba"
    title = "Mitsuba"
    written = "mitsuba[:<integrator>][?variant=..&max_depth=..&rr_depth=..&emitter_samples=..&bsdf_samples=..&mesh=..]"
    usage = "mitsuba"
    environment_key = "mitsuba"
    capabilities = Capabilities(moments=False, audit=False, independent_pixels=True, parallel=False,
                                reproducible="probed", pixel_filters="any", cost="measured")

    def default_name(self) -> str:
        return "path"

    def make(self, spec):
        return MitsubaRenderer.from_spec(spec)

    def theory_config(self, spec):
        """Mitsuba's ``path`` / ``ptracer``: BSDF sampling with the throughput RR rule
        q = min(max beta, 0.95) from ``rr_depth`` (default 5), as our mis-power with that depth."""
        if spec.name in ("path", "ptracer"):
            from estimators import get_variant
            return get_variant("mis-power").replace(rr_depth=int(spec.option("rr_depth", 5)))
        return None

    def expressible(self, scene, spec) -> str:
        from analytic_scenes import export as X
        try:
            X.to_mitsuba_xml(scene, pixel_filter=spec.pixel_filter)
        except X.UnsupportedExport as e:
            return f"not expressible for this renderer: {e}"
        if spec.name == "direct":
            if not single_bounce(scene):
                return "direct lighting only: this scene's answer needs more than one bounce"
            if spec.option("bsdf_samples") == 0 and has_delta(scene):
                return "emitter samples only: light sampling cannot reach light through a delta (mirror) lobe"
        elif spec.name == "ptracer" and has_delta(scene):
            return "a light tracer cannot connect to a pinhole camera through a delta lobe the camera sees"
        return ""

    def estimator_skip(self, entry, scene, spec, finite_needed: bool) -> str:
        tc = self.theory_config(spec)
        if tc is not None:
            ok, why = finite_variance(scene, tc)
            if not ok:
                return why + " (Mitsuba's RR rule; the batch-means test is not calibrated)"
        return ""

    def on_triangles(self, spec, segments: int):
        return spec.with_options(mesh=int(segments))

    def vary(self, axis: str, spec, ctx):
        if axis == "depth" and spec.name == "path":
            return [Variation(f"max_depth {d}", spec.with_options(max_depth=d), f"max_depth {d}", d, d) for d in DEPTHS]
        if axis == "technique":
            if not ctx.truncatable:
                return "Mitsuba's techniques are set in its direct integrator, and this scene has no two-vertex closed form"
            out = []
            for name, o in {"bsdf": dict(emitter_samples=0, bsdf_samples=1), "light": dict(emitter_samples=1, bsdf_samples=0),
                            "mis": dict(emitter_samples=1, bsdf_samples=1)}.items():
                if name == "light" and ctx.delta:
                    continue        # light sampling cannot reach light through a delta lobe
                sp = spec.respec("mitsuba:direct").with_options(variant=spec.option("variant"), **o)
                out.append(Variation(TECHNIQUES[name] + " (direct, 2 vertices)", sp, TECHNIQUES[name] + " (direct)", name, 2))
            return out
        if axis == "roulette" and spec.name == "path":
            d = ROULETTE_DEPTH
            return [Variation(f"Russian roulette from vertex 1 at max_depth {d}", spec.with_options(max_depth=d, rr_depth=1),
                              f"RR on, max_depth {d}", "on", d),
                    Variation(f"no Russian roulette at max_depth {d}", spec.with_options(max_depth=d, rr_depth=1000),
                              f"RR off, max_depth {d}", "off", d)]
        return super().vary(axis, spec, ctx)

    def with_shorthands(self, spec, *, integrator=None, emitter_samples=None, bsdf_samples=None, variant=None):
        """``--integrator``, ``--emitter-samples``, ``--bsdf-samples``, ``--mitsuba-variant`` as options."""
        if bsdf_samples is not None and bsdf_samples < 0:
            raise FurnaceError(f"--bsdf-samples must be >= 0, got {bsdf_samples}")
        given = spec.display if spec.display != spec._derived_display() else None
        base = spec.respec(f"mitsuba:{integrator or spec.name}", independent_pixels=spec.independent_pixels,
                           gain=spec.gain, display=given, pixel_filter=spec.pixel_filter)
        return base.with_options(**dict(spec.options)).with_options(
            emitter_samples=emitter_samples, bsdf_samples=bsdf_samples, variant=variant)

    def note(self, spec) -> str:
        variant, note = resolve_variant(spec.option("variant", "auto"))
        return f"Mitsuba variant that ran: {variant} ({note or 'as requested'})"

    def environment(self) -> dict:
        variant, note = resolve_variant("auto")
        return {"variant": variant, "note": note or "as requested"}


ADAPTER = MitsubaAdapter()
