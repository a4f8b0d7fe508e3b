"""The reference tracer's output: per-pixel sums of samples over windows of paths.

``render_sums(scene, cfg, spp, seed)`` is where :mod:`estimators` ends: raw
float64 sums, counts and which kernel ran. The harness turns them into a
``Batch`` (``harness.renderers.reference``).
"""
from __future__ import annotations

import threading

import numpy as np

from analytic_scenes.model import Scene
from .compiled import compile_scene
from .config import ConfigError, EstimatorConfig
from .fast import FastTracer, ineligible
from . import sampling as S
from .film import FilmRays, scene_dark_pixels
from .moments import add_moments
from .tracer import PathTracer

__all__ = ["make_tracer", "render_sums", "WINDOW_CHUNKS", "SampleAudit"]


class SampleAudit:
    """Counts of samples (paths) that were non-finite, negative or above ``threshold``
    (``Scene.absurd_sample``) in any channel, and where the first of each was: (row, column, sample index within the pixel)."""

    KINDS = ("nonfinite", "negative", "huge")

    def __init__(self, threshold: float):
        self.threshold = float(threshold)
        self.counts = dict.fromkeys(self.KINDS, 0)
        self.first: dict = {}

    @property
    def nonfinite(self) -> int:
        return self.counts["nonfinite"]

    def add(self, L, a: int, spp: int, width: int, scale: float = 1.0, pixels=None) -> np.ndarray:
        """Audit the samples L (channels, n) of paths a .. a + n - 1 (numbered pixel by pixel, over
        the flat pixel indices ``pixels`` where only those are traced);
        ``scale``: the fast kernel's one-channel L times its colour's largest channel (a column,
        one per row of L, where its rows are classes of different colours). Returns
        which samples are finite (the caller zeroes the others), or None where all are.

        First one minimum and one maximum per row (they propagate NaN): where every row's
        least sample is >= 0 and its largest finite and within the threshold, there is
        nothing to count, and the per-sample masks are not built (a window of 2^19 two-row
        float32 samples: 0.10 ms against 1.47 ms with the masks)."""
        if L.shape[1]:
            with np.errstate(invalid="ignore"):
                lo, hi = L.min(axis=1), L.max(axis=1)
                thr = self.threshold / np.asarray(scale, float).reshape(-1)
                if (lo >= 0).all() and np.isfinite(hi).all() and (hi <= thr).all():
                    return None
        fin = np.isfinite(L).all(axis=0)
        with np.errstate(invalid="ignore"):
            masks = {"nonfinite": ~fin, "negative": fin & (L < 0).any(axis=0),
                     "huge": fin & (L > self.threshold / scale).any(axis=0)}
        for kind, m in masks.items():
            n = int(np.count_nonzero(m))
            if not n:
                continue
            self.counts[kind] += n
            if kind not in self.first:
                j = a + int(np.argmax(m))
                row, col = divmod(int(j // spp if pixels is None else pixels[j // spp]), width)
                self.first[kind] = (int(row), int(col), int(j % spp))
        return fin

    def as_dict(self) -> dict:
        return {"counts": dict(self.counts), "first": {k: list(v) for k, v in self.first.items()},
                "huge_above": self.threshold}


WINDOW_CHUNKS = 16
"""Chunks per window of the fast kernel: its pool refills from the window, so
only the window's last paths run in a thinning pool."""


def make_tracer(C, cfg: EstimatorConfig):
    """The fast kernel where the scene is in its class (and ``cfg.kernel`` allows), else the general loop."""
    why = ineligible(C, cfg)
    if cfg.kernel == "fast" and why:
        raise ConfigError(f"EstimatorConfig.kernel='fast' cannot render this scene: {why}")
    if cfg.kernel == "fast" or (cfg.kernel == "auto" and C.specialised and why is None):
        return FastTracer(C, cfg)
    tracer = PathTracer(C, cfg)
    tracer.dark = scene_dark_pixels(C)
    return tracer


_LOCAL = threading.local()
TRACER_CACHE = 8
"""Tracers kept per thread, keyed by (scene, config): the harness renders one case's batches
one after another, and compiling the scene and building the tracer cost 0.5-0.9 ms a call,
a third of a 12x12 x 8 spp batch."""


def tracer_for(scene: Scene, cfg: EstimatorConfig):
    """The tracer of (scene, cfg), made once per thread and kept for the last ``TRACER_CACHE``
    pairs (scenes and configs are frozen; a tracer keeps no state from one run to the next
    but its count of truncated paths, which ``render_sums`` resets)."""
    cache = getattr(_LOCAL, "tracers", None)
    if cache is None:
        cache = _LOCAL.tracers = {}
    key = (scene, cfg)
    tracer = cache.pop(key, None)
    if tracer is None:
        tracer = make_tracer(compile_scene(scene, specialise=cfg.specialise), cfg)
        while len(cache) >= TRACER_CACHE:
            cache.pop(next(iter(cache)))
    cache[key] = tracer                    # (most recently used last)
    tracer.truncated = 0
    return tracer


def render_sums(scene: Scene, cfg: EstimatorConfig, spp: int, seed: int):
    """Per-pixel sums of samples, squares and cubes (``spp`` samples, float64), the
    :class:`SampleAudit` of the samples (non-finite ones are summed as 0), the count of
    paths stopped at the hard depth cap, and which kernel ran (``fast`` or ``general``).

    Paths are numbered pixel by pixel (spp consecutive paths each) and traced
    in windows of paths, each with its own stream spawned from ``seed``, so
    memory is bounded and the result depends on nothing but (scene, cfg, spp,
    seed). The general loop takes a window of ``cfg.chunk`` paths at a time;
    the fast kernel about ``WINDOW_CHUNKS`` chunks (whole pixels where spp
    allows), admitting paths into a pool of ``cfg.chunk`` live ones as others end. Neither
    traces a path of a pixel whose every ray leaves a scene without an environment light
    (the tracer's ``dark``, :func:`~estimators.film.scene_dark_pixels`): its sums are 0, and the
    paths are numbered over the other pixels."""
    tracer = tracer_for(scene, cfg)
    fast = isinstance(tracer, FastTracer)
    cam = scene.camera
    H, W = cam.height, cam.width
    npix = H * W
    # dark pixels see nothing (every sample 0): paths are numbered over the others
    live = np.flatnonzero(~tracer.dark) if tracer.dark is not None else None
    total = (npix if live is None else live.size) * spp
    window = cfg.chunk
    if fast:
        window *= WINDOW_CHUNKS
        if spp <= window:
            window -= window % spp
    n_win = -(-total // window)
    seqs = np.random.SeedSequence(seed).spawn(n_win)
    # power, channel, pixel. The fast kernel traces one channel where every path's radiance is
    # a scalar times the colour of its class (``FastTracer.palette``: grey albedos and one light
    # colour, one class; a tinted plane under lights of one colour, two): its sums are one row
    # per class, and the classes' colours scale them at the end (a third or two thirds of the
    # work of summing three channels)
    palette = tracer.palette if fast else None
    sums = np.zeros((3, 3 if palette is None else len(palette), npix if live is None else live.size))
    audit = SampleAudit(scene.absurd_sample)
    origin = np.asarray(cam.origin, float)

    def film(a, b, rng):
        """Rows, columns and film offsets of paths a..b-1."""
        pix = np.arange(a, b) // spp
        if live is not None:
            pix = live[pix]
        rows, cols = np.divmod(pix, W)
        if cfg.pixel == "box":
            uv = rng.random((2, b - a))
        else:
            uv = np.full((2, b - a), 0.5)
        return rows, cols, uv

    rays = FilmRays(cam, spp, cfg.pixel, tracer.dt, live) if fast else None
    for wi in range(n_win):
        # the fast kernel draws ~7 numbers per vertex: SFC64 is the fastest of NumPy's generators
        rng = np.random.Generator((np.random.SFC64 if fast else np.random.PCG64)(seqs[wi]))
        if cfg.force_u is not None and not fast:
            rng = S.ForcedEnds(rng, cfg.force_u)          # (the fast kernel's Sampler forces its own)
        a, b = wi * window, min(total, (wi + 1) * window)
        if fast:
            def camera(i, j, rng, out=None, a=a):
                # (film offsets: float32 uniforms, 2^-23 of a pixel)
                return rays(a + i, a + j, lambda rows, n: tracer.sampler.uniform(rng, rows, n, single=True), out)
            L = tracer.run(b - a, camera, rng)
            if tracer.path_class is not None:
                # a row per class, each path's radiance in its class's row and 0 in the other: L x
                # class and L - that (exact; a non-finite L makes both rows non-finite, and the
                # audit counts the path once; 15x faster than np.where)
                L2 = np.empty((2, L.shape[1]), L.dtype)
                np.multiply(L[0], tracer.path_class, out=L2[1])     # (path_class: 0.0 or 1.0)
                np.subtract(L[0], L2[1], out=L2[0])
                L = L2
        else:
            rows, cols, uv = film(a, b, rng)
            d = cam.directions(rows, cols, uv[0], uv[1])
            L = tracer.trace(np.broadcast_to(origin, d.shape), d, rng).T
        finite = audit.add(L, a, spp, W, 1.0 if palette is None else
                           float(palette.max()) if len(palette) == 1 else palette.max(axis=1)[:, None], live)
        if finite is not None and not finite.all():
            L[:, ~finite] = 0.0
        add_moments(sums, L, a, spp)
    if live is not None:
        full = np.zeros(sums.shape[:2] + (npix,))
        full[:, :, live] = sums
        sums = full
    if palette is not None:
        powers = palette[None, :, :] ** np.arange(1, 4)[:, None, None]      # (power, class, channel)
        rgb = sums[:, :1] * powers[:, 0, :, None]
        for j in range(1, len(palette)):
            rgb += sums[:, j:j + 1] * powers[:, j, :, None]
        sums = rgb
    s1, s2, s3 = (sums[k].T.reshape(H, W, 3) for k in range(3))
    return s1, s2, s3, audit, tracer.truncated, "fast" if fast else "general"
