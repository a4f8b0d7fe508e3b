"""``ReferenceRenderer``: the project's own tracer behind the renderer protocol."""
from __future__ import annotations

import math
import time

import numpy as np

from analytic_scenes.model import Scene
from harness.batch import Batch
from .compiled import compile_scene
from .config import ConfigError, EstimatorConfig
from .fast import FastTracer, ineligible
from .tracer import PathTracer
from .variants import get_variant

__all__ = ["ReferenceRenderer", "render_sums"]


def make_tracer(C, cfg: EstimatorConfig):
    """The fast kernel where the scene is in its class (and ``cfg.kernel`` allows), else the general loop."""
    why = ineligible(C, cfg)
    if cfg.kernel == "fast" and why:
        raise ConfigError(f"EstimatorConfig.kernel='fast' cannot render this scene: {why}")
    if cfg.kernel == "fast" or (cfg.kernel == "auto" and C.specialised and why is None):
        return FastTracer(C, cfg)
    return PathTracer(C, cfg)


class _FilmRays:
    """Camera rays of paths a..b-1 (spp consecutive paths per pixel, pixels in row-major
    order) as rows (3, n) in the tracer's dtype: ``Camera.directions``, rearranged so
    the per-pixel part is computed once per image and zero basis components cost nothing."""

    def __init__(self, cam, spp: int, pixel: str, dtype):
        self.spp, self.box, self.dt = spp, pixel == "box", dtype
        right, up, fwd = cam.frame()
        th = math.tan(math.radians(cam.fov) / 2)
        self.sx = 2.0 * th / cam.height                  # film x per pixel column
        self.sy = -2.0 * th / cam.height                 # film y per pixel row
        self.x0 = -th * cam.width / cam.height
        self.y0 = th
        self.W = cam.width
        self.basis = (right.tolist(), up.tolist(), fwd.tolist())     # Python floats keep float32 float32

    def __call__(self, a, b, uniform):
        """uniform(rows, n) -> film offsets in [0, 1)."""
        dt, spp = self.dt, self.spp
        p0, p1 = a // spp, (b - 1) // spp + 1
        rows, cols = np.divmod(np.arange(p0, p1), self.W)
        # per pixel: film position of its corner (or centre); paths repeat it
        x = cols.astype(dt)
        y = rows.astype(dt)
        if not self.box:
            x += 0.5
            y += 0.5
        x *= self.sx
        x += self.x0
        y *= self.sy
        y += self.y0
        if p1 - p0 > 1 or b - a != spp:
            counts = np.full(p1 - p0, spp)
            counts[0] = min(b, (p0 + 1) * spp) - a
            if p1 - p0 > 1:
                counts[-1] = b - (p1 - 1) * spp
            x = np.repeat(x, counts)
            y = np.repeat(y, counts)
        else:
            x = np.repeat(x, spp)
            y = np.repeat(y, spp)
        if self.box:
            uv = uniform(2, b - a)
            uv[0] *= self.sx
            uv[1] *= self.sy
            x += uv[0]
            y += uv[1]
        right, up, fwd = self.basis
        n = b - a
        d = np.empty((3, n), dt)
        tmp = np.empty(n, dt)
        for i in range(3):
            if right[i] != 0:
                np.multiply(x, right[i], out=d[i])
            else:
                d[i] = 0.0
            if up[i] != 0:
                np.multiply(y, up[i], out=tmp)
                d[i] += tmp
            if fwd[i] != 0:
                d[i] += fwd[i]
        nrm = np.einsum("ij,ij->j", d, d, out=tmp)
        np.sqrt(nrm, out=nrm)
        d *= np.reciprocal(nrm, out=nrm)
        return d


def _add_moments(sums, L, a, spp):
    """Adds sums of L, L^2, L^3 (L: (c, n) samples of paths a..a+n-1) to their pixels
    in ``sums`` (power, channel, pixel: (3, c, pixels)). Where the paths are whole pixels the sums
    are matrix-vector products over cache-sized blocks (BLAS: ~3x faster than
    ``reduceat``); otherwise runs are summed with ``reduceat``."""
    n = L.shape[1]
    if a % spp == 0 and n % spp == 0:
        p0 = a // spp
        block = max(spp, (1 << 14) // spp * spp)
        ones = np.ones(spp)
        nch = L.shape[0]
        M = np.empty((3, nch, min(block, n)))
        for s in range(0, n, block):
            e = min(n, s + block)
            m = M[:, :, : e - s]
            m[0] = L[:, s:e]
            np.multiply(m[0], m[0], out=m[1])
            np.multiply(m[1], m[0], out=m[2])
            sums[:, :, p0 + s // spp: p0 + e // spp] += (m.reshape(-1, spp) @ ones).reshape(3, nch, -1)
        return
    L = L.astype(np.float64, copy=False)    # (float32 samples: sum in float64)
    first = (-a) % spp                      # offset of the first pixel boundary
    starts = np.arange(first, n, spp)
    if first:
        starts = np.concatenate([[0], starts])
    upix = (a + starts) // spp
    sums[0][:, upix] += np.add.reduceat(L, starts, axis=1)
    L2 = L * L
    sums[1][:, upix] += np.add.reduceat(L2, starts, axis=1)
    L2 *= L
    sums[2][:, upix] += np.add.reduceat(L2, starts, axis=1)


def render_sums(scene: Scene, cfg: EstimatorConfig, spp: int, seed: int):
    """Per-pixel sums of samples, squares and cubes (``spp`` samples, float64), the
    count of non-finite samples and of paths stopped at the hard depth cap, and
    which kernel ran (``fast`` or ``general``).

    Paths are numbered pixel by pixel (spp consecutive paths each) and traced
    in windows of paths, each with its own stream spawned from ``seed``, so
    memory is bounded and the result depends on nothing but (scene, cfg, spp,
    seed). The general loop takes a window of ``cfg.chunk`` paths at a time;
    the fast kernel about ``WINDOW_CHUNKS`` chunks (whole pixels where spp
    allows), admitting paths into a pool of ``cfg.chunk`` live ones as others end."""
    C = compile_scene(scene, specialise=cfg.specialise)
    tracer = make_tracer(C, cfg)
    fast = isinstance(tracer, FastTracer)
    cam = scene.camera
    H, W = cam.height, cam.width
    npix = H * W
    total = npix * spp
    window = cfg.chunk
    if fast:
        window *= WINDOW_CHUNKS
        if spp <= window:
            window -= window % spp
    n_win = -(-total // window)
    seqs = np.random.SeedSequence(seed).spawn(n_win)
    # power, channel, pixel. The fast kernel traces one channel where every path's radiance is
    # a scalar times one colour (grey albedos, one light colour): its sums are one channel, and
    # the colour's powers scale them at the end (a third of the work of summing three channels)
    colour = getattr(tracer, "colour", None) if fast else None
    sums = np.zeros((3, 1 if colour is not None else 3, npix))
    bad = 0
    origin = np.asarray(cam.origin, float)

    def film(a, b, rng):
        """Rows, columns and film offsets of paths a..b-1."""
        pix = np.arange(a, b) // spp
        rows, cols = np.divmod(pix, W)
        if cfg.pixel == "box":
            uv = rng.random((2, b - a))
        else:
            uv = np.full((2, b - a), 0.5)
        return rows, cols, uv

    rays = _FilmRays(cam, spp, cfg.pixel, tracer.dt) if fast else None
    for wi in range(n_win):
        # the fast kernel draws ~7 numbers per vertex: SFC64 is the fastest of NumPy's generators
        rng = np.random.Generator((np.random.SFC64 if fast else np.random.PCG64)(seqs[wi]))
        a, b = wi * window, min(total, (wi + 1) * window)
        if fast:
            def camera(i, j, rng, a=a):
                # (film offsets: float32 uniforms, 2^-23 of a pixel)
                return rays(a + i, a + j, lambda rows, n: tracer.uniform(rng, rows, n, single=True))
            L = tracer.run(b - a, camera, rng)
        else:
            rows, cols, uv = film(a, b, rng)
            d = cam.directions(rows, cols, uv[0], uv[1])
            L = tracer.trace(np.broadcast_to(origin, d.shape), d, rng).T
        finite = np.isfinite(L).all(axis=0)
        if not finite.all():
            bad += int((~finite).sum())
            L[:, ~finite] = 0.0
        _add_moments(sums, L, a, spp)
    if colour is not None:
        sums = sums * (colour[None, :] ** np.arange(1, 4)[:, None])[:, :, None]
    s1, s2, s3 = (sums[k].T.reshape(H, W, 3) for k in range(3))
    return s1, s2, s3, bad, tracer.truncated, "fast" if fast else "general"


WINDOW_CHUNKS = 16
"""Chunks per window of the fast kernel: its pool refills from the window, so
only the window's last paths run in a thinning pool."""


class ReferenceRenderer:
    """``render(scene, spp, seed) -> Batch`` with a named variant or a config."""

    def __init__(self, variant: str | EstimatorConfig = "mis-power", **overrides):
        self.config = get_variant(variant) if isinstance(variant, str) else variant
        if overrides:
            self.config = self.config.replace(**overrides)
        self.name = f"reference:{variant}" if isinstance(variant, str) else "reference:custom"

    def render(self, scene: Scene, spp: int, seed: int) -> Batch:
        if isinstance(spp, bool) or not isinstance(spp, (int, np.integer)) or spp < 1:
            raise ValueError(f"spp must be an integer >= 1, got {spp!r}")
        t0 = time.perf_counter()
        s1, s2, s3, bad, truncated, kernel = render_sums(scene, self.config, int(spp), int(seed))
        return Batch(mean=s1 / spp, spp=int(spp), seed=int(seed), seconds=time.perf_counter() - t0,
                     second_moment=s2 / spp, third_moment=s3 / spp, nonfinite=bad,
                     meta={"renderer": self.name, "truncated_paths": truncated, "kernel": kernel})
