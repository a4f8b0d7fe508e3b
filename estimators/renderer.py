"""``ReferenceRenderer``: the project's own tracer behind the renderer protocol."""
from __future__ import annotations

import time

import numpy as np

from analytic_scenes.model import Scene
from harness.batch import Batch
from .compiled import compile_scene
from .config import EstimatorConfig
from .tracer import PathTracer
from .variants import get_variant

__all__ = ["ReferenceRenderer", "render_sums"]


def render_sums(scene: Scene, cfg: EstimatorConfig, spp: int, seed: int):
    """Per-pixel sums of samples, squares and cubes (``spp`` samples, float64), plus the
    count of non-finite samples and of paths stopped at the hard depth cap.
    Samples are processed in chunks of
    ``cfg.chunk`` paths, each with its own stream spawned from ``seed``, so
    memory is bounded and the result does not depend on anything but
    (scene, cfg, spp, seed)."""
    C = compile_scene(scene, specialise=cfg.specialise)
    tracer = PathTracer(C, cfg)
    cam = scene.camera
    H, W = cam.height, cam.width
    npix = H * W
    total = npix * spp
    n_chunks = -(-total // cfg.chunk)
    seqs = np.random.SeedSequence(seed).spawn(n_chunks)
    s1 = np.zeros((npix, 3))
    s2 = np.zeros((npix, 3))
    s3 = np.zeros((npix, 3))
    bad = 0
    origin = np.asarray(cam.origin, float)
    for ci in range(n_chunks):
        rng = np.random.Generator(np.random.PCG64(seqs[ci]))
        a, b = ci * cfg.chunk, min(total, (ci + 1) * cfg.chunk)
        pix = np.arange(a, b) // spp
        rows, cols = np.divmod(pix, W)
        if cfg.pixel == "box":
            uv = rng.random((2, b - a))
        else:
            uv = np.full((2, b - a), 0.5)
        d = cam.directions(rows, cols, uv[0], uv[1])
        o = np.broadcast_to(origin, d.shape)
        L = tracer.trace(o, d, rng).astype(np.float64)
        finite = np.all(np.isfinite(L), axis=1)
        if not finite.all():
            bad += int((~finite).sum())
            L[~finite] = 0.0
        for ch in range(3):
            s1[:, ch] += np.bincount(pix, weights=L[:, ch], minlength=npix)
            sq = L[:, ch] ** 2
            s2[:, ch] += np.bincount(pix, weights=sq, minlength=npix)
            s3[:, ch] += np.bincount(pix, weights=sq * L[:, ch], minlength=npix)
    return s1.reshape(H, W, 3), s2.reshape(H, W, 3), s3.reshape(H, W, 3), bad, tracer.truncated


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
        s1, s2, s3, bad, truncated = render_sums(scene, self.config, int(spp), int(seed))
        return Batch(mean=s1 / spp, spp=int(spp), seed=int(seed), seconds=time.perf_counter() - t0,
                     second_moment=s2 / spp, third_moment=s3 / spp, nonfinite=bad,
                     meta={"renderer": self.name, "truncated_paths": truncated})
