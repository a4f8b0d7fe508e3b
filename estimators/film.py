"""Camera rays of the fast kernel, as rows (3, n) in the tracer's dtype, and the
pixels none of whose rays meets the scene (which it does not trace).

``Camera.directions`` rearranged for speed: the per-pixel part is computed
once per image, and zero basis components cost nothing. A test pins the two
equal; a change of the camera model must be made in ``Camera.directions``
and here (``dark_pixels`` reads the camera through ``Camera.directions``).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["FilmRays", "dark_pixels", "scene_dark_pixels", "DARK_MARGIN"]


class FilmRays:
    """Camera rays of paths a..b-1 (spp consecutive paths per pixel, pixels in row-major
    order) as rows (3, n) in the tracer's dtype: ``Camera.directions``, rearranged so
    the per-pixel part is computed once per image and zero basis components cost nothing."""

    def __init__(self, cam, spp: int, pixel: str, dtype, pixels=None):
        """``pixels``: the pixels traced, in order (flat row-major indices; paths are numbered
        over them, spp a pixel), where some are skipped (:func:`dark_pixels`); None: all."""
        self.spp, self.box, self.dt = spp, pixel == "box", dtype
        self.pixels = pixels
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
        rows, cols = np.divmod(np.arange(p0, p1) if self.pixels is None else self.pixels[p0:p1], self.W)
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


DARK_MARGIN = 1e-3
"""How far a pixel's rays must clear a shape to count as missing it: in radians for a bounding
sphere, in edge lengths for a rectangle. Far more than the float32 rounding of a camera ray's
direction (~1e-7)."""


def dark_pixels(cam, spheres=(), rects=()) -> np.ndarray | None:
    """The pixels that see nothing, as a (height * width,) bool array (row-major), or None where
    there are none: every ray through the pixel's footprint on the film misses every sphere of
    ``spheres`` ((centre, radius): the scene's spheres, and a bounding sphere of each disk) and
    every rectangle of ``rects`` ((corner, edge0, edge1)), so with no environment light each of
    its samples is exactly 0.

    Conservative. The footprint's rays (any film offset in [0, 1)^2, the box filter's and the
    centre's alike) are the convex hull of its four corner rays.
    - A sphere: those lie in the cone about the centre ray through the corners (a cone of
      half-angle below 90 degrees is convex), which misses a sphere seen at angular radius
      asin(r / distance) about the direction of its centre if the angle between the two axes
      exceeds both half-angles by DARK_MARGIN.
    - A rectangle: where all four corner rays point away from its plane, so do all the rays
      between them. Where all four meet the plane in front of the camera, the footprint's rays
      meet it in the convex hull of those four points; it misses the rectangle if the four lie
      beyond one of its edges (in the edges' coordinates, below -DARK_MARGIN or above
      1 + DARK_MARGIN). Otherwise the pixel may see it.
    A camera inside or on a sphere sees it everywhere: no pixel is dark."""
    o = np.asarray(cam.origin, float)
    seen = []                                           # (direction of the centre, angular radius)
    for c, r in spheres:
        v = np.asarray(c, float) - o
        dist = float(np.linalg.norm(v))
        if not dist > float(r) * (1 + 1e-9):
            return None
        seen.append((v / dist, math.asin(min(1.0, float(r) / dist))))
    H, W = cam.height, cam.width
    n = H * W
    rows, cols = np.divmod(np.arange(n), W)
    centre = cam.directions(rows, cols, np.full(n, 0.5), np.full(n, 0.5))
    corners = [cam.directions(rows, cols, np.full(n, u), np.full(n, v))
               for u, v in ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0))]
    dark = np.ones(n, bool)
    if seen:
        half = np.max([_angle(centre, k) for k in corners], axis=0)
        for axis, radius in seen:
            dark &= _angle(centre, np.broadcast_to(axis, centre.shape)) > half + radius + DARK_MARGIN
    for c, e0, e1 in rects:
        c, e0, e1 = (np.asarray(x, float) for x in (c, e0, e1))
        nrm = np.cross(e0, e1)
        h = float((c - o) @ nrm)                        # the plane is o.n + h away along n
        if h == 0.0:
            return None
        dn = np.stack([k @ nrm for k in corners])       # (4, n)
        away = np.all(dn * h <= 0.0, axis=0)            # no corner ray meets the plane in front
        front = np.all(dn * h > 0.0, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = h / dn                                  # (4, n), > 0 where ``front``
        # the points' coordinates along the edges (the dual basis: edges need not be orthogonal)
        g = np.linalg.inv(np.array([[e0 @ e0, e0 @ e1], [e0 @ e1, e1 @ e1]]))
        rel = [o - c + t[k][:, None] * corners[k] for k in range(4)]
        st = np.stack([np.stack([x @ e0, x @ e1]) for x in rel])            # (4, 2, n)
        st = np.einsum("ij,kjn->kin", g, st)
        beyond = np.zeros(n, bool)
        for a in range(2):
            beyond |= np.all(st[:, a] < -DARK_MARGIN, axis=0) | np.all(st[:, a] > 1 + DARK_MARGIN, axis=0)
        dark &= away | (front & beyond)
    return dark if dark.any() else None


def scene_dark_pixels(C) -> np.ndarray | None:
    """:func:`dark_pixels` of a compiled scene's camera and shapes (spheres, each disk's bounding
    sphere, rectangles), or None where it has an environment light (a ray that leaves the scene
    sees it) or no dark pixel."""
    if C.env is not None:
        return None
    spheres = [(c, r) for c, r in zip(C.sph_c, C.sph_r)] + [(c, r) for c, r in zip(C.disk_c, C.disk_r)]
    return dark_pixels(C.scene.camera, spheres, list(zip(C.rect_c, C.rect_e0, C.rect_e1)))


def _angle(a, b):
    """Angles between the unit rows of a and b (atan2 of |a x b| and a.b: accurate near 0)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))
