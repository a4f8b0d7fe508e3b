"""Camera rays of the fast kernel, as rows (3, n) in the tracer's dtype.

``Camera.directions`` rearranged for speed: the per-pixel part is computed
once per image, and zero basis components cost nothing. A test pins the two
equal; a change of the camera model must be made in ``Camera.directions``
and here.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["FilmRays"]


class FilmRays:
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

    def __call__(self, a, b, uniform, out=None):
        """uniform(rows, n) -> film offsets in [0, 1). ``out``: a (3, b - a) block to write the
        directions into (the kernel's pool state: no array of their own, no copy)."""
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
        d = np.empty((3, n), dt) if out is None else out
        tmp = np.empty(n, dt)
        for i in range(3):
            terms = [(v, c[i]) for v, c in ((x, right), (y, up)) if c[i] != 0]
            if not terms:
                d[i] = fwd[i]
                continue
            np.multiply(terms[0][0], terms[0][1], out=d[i])
            for v, c in terms[1:]:
                np.multiply(v, c, out=tmp)
                d[i] += tmp
            if fwd[i] != 0:
                d[i] += fwd[i]
        nrm = np.einsum("ij,ij->j", d, d, out=tmp)
        np.sqrt(nrm, out=nrm)
        d *= np.reciprocal(nrm, out=nrm)
        return d
