"""Per-pixel sums of samples, squares and cubes (float64)."""
from __future__ import annotations

import numpy as np

__all__ = ["add_moments"]


def add_moments(sums, L, a, spp):
    """Adds sums of L, L^2, L^3 (L: (c, n) samples of paths a..a+n-1) to their pixels
    in ``sums`` (power, channel, pixel: (3, c, pixels)). Where the paths are whole pixels the sums
    are matrix-vector products over cache-sized blocks (BLAS: ~3x faster than
    ``reduceat``), or at 1 spp the samples themselves; otherwise runs are summed with ``reduceat``."""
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
            dst = sums[:, :, p0 + s // spp: p0 + e // spp]
            if spp == 1:
                dst += m                      # (a product with ones(1) per sample: 3.4x slower)
            else:
                dst += (m.reshape(-1, spp) @ ones).reshape(3, nch, -1)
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
