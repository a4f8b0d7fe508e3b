"""Geometry of the fast kernel: shapes as named tuples in the kernel's dtype,
closest hits, geometric normals and shadow rays, on rows (3, n).

Constants are stored in the kernel's dtype (a NumPy float64 scalar times a
float32 array would silently give float64); scalars as Python floats.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..compiled import Compiled
from .rows import dot, lin

__all__ = ["SphereShape", "RectShape", "DiskShape", "Hits", "Geometry"]


class SphereShape(NamedTuple):
    kind: str            # "sphere"
    obj: int             # object index
    c: np.ndarray        # centre, (3, 1)
    r2: float            # radius squared
    at0: bool            # centred at the origin (o - c is o)
    r: float
    inward: bool


class RectShape(NamedTuple):
    """Parallelogram: plane n.p = nc; (p - corner) . a0 and . a1 in [0, 1] (dual basis)."""
    kind: str            # "rect"
    obj: int
    n: np.ndarray        # unit normal (3,)
    nc: float            # n . corner
    a0: np.ndarray
    c0: float            # a0 . corner
    a1: np.ndarray
    c1: float            # a1 . corner


class DiskShape(NamedTuple):
    kind: str            # "disk"
    obj: int
    n: np.ndarray
    nc: float            # n . centre
    c: np.ndarray        # centre (3,)
    r2: float


class Hits(NamedTuple):
    """Closest hits: ray parameter t, object index (None: every ray hit the enclosure), and for
    the enclosure b = (o - c).d, from which the hit's cosine follows (else None)."""
    t: np.ndarray
    obj: np.ndarray | None
    b: np.ndarray | None


def build_shapes(C: Compiled, dt) -> list:
    shapes: list = []
    for k in range(len(C.sph_r)):
        c = C.sph_c[k]
        shapes.append(SphereShape("sphere", int(C.sph_obj[k]), c.astype(dt)[:, None], float(C.sph_r[k]) ** 2,
                                  not np.any(c), float(C.sph_r[k]), bool(C.sph_in[k])))
    for k in range(len(C.rect_obj)):
        c, nk, a0, a1 = C.rect_c[k], C.rect_n[k], C.rect_a0[k], C.rect_a1[k]
        shapes.append(RectShape("rect", int(C.rect_obj[k]), nk.astype(dt), float(nk @ c), a0.astype(dt),
                                float(a0 @ c), a1.astype(dt), float(a1 @ c)))
    for k in range(len(C.disk_obj)):
        c, nk = C.disk_c[k], C.disk_n[k]
        shapes.append(DiskShape("disk", int(C.disk_obj[k]), nk.astype(dt), float(nk @ c), c.astype(dt),
                                float(C.disk_r[k]) ** 2))
    return shapes


def _sphere_roots(b, disc, cc, t_eps):
    """The ray parameter of a sphere hit from the quadratic's b, discriminant and c
    (:meth:`Geometry._sphere_disc`): the near root -b - sqrt(disc), or the far one where the near
    is at or behind t_eps (from outside, c > 0, the roots have the same sign: the far one is never
    needed). ``b`` and ``disc`` are overwritten (``b`` becomes the result)."""
    np.maximum(disc, 0.0, out=disc)
    np.sqrt(disc, out=disc)
    tk = np.negative(b, out=b)
    tk -= disc
    if not (np.ndim(cc) == 0 and cc > 0):
        far = tk <= t_eps
        if far.any():
            disc += disc
            disc *= far
            tk += disc
    return tk


class Geometry:
    """The shapes of a compiled scene. ``enclosure``: the camera inside one inward sphere and
    nothing else, so every ray's hit is that sphere's far root and no shadow ray can be blocked."""

    def __init__(self, C: Compiled, dt, shrink: float):
        self.dt, self.shrink = dt, shrink
        self.shapes = build_shapes(C, dt)
        self.lights = C.lights
        self.enclosure = bool(C.visibility_certain and len(C.obj_material) == 1 and self.shapes[0].kind == "sphere")
        self._occluder_cache: dict = {}

    def intersect(self, o, d, t_eps, skip=None, on_enclosure=False) -> Hits:
        """Closest hit with t > t_eps. ``o`` may be one origin (3, 1) for all rays. ``skip``: a flat
        object every ray starts on (it cannot hit it again). ``on_enclosure``: every origin is a
        point of the enclosure (a path vertex, not the camera), so the hit is the chord's other end."""
        n = d.shape[1]
        dt = self.dt
        if self.enclosure:
            sh = self.shapes[0]
            oc = o if sh.at0 else o - sh.c
            b = dot(oc, d, np.empty(n, dt))
            if on_enclosure:
                # |o - c| = R: the roots are 0 and -2 (o - c).d (the quadratic's constant
                # term |o - c|^2 - R^2 is zero up to rounding, so it is not computed)
                return Hits(b * -2.0, None, b)
            cc = dot(oc, oc, np.empty(n, dt))
            cc -= sh.r2
            disc = np.multiply(b, b)
            disc -= cc
            np.maximum(disc, 0.0, out=disc)
            np.sqrt(disc, out=disc)
            disc -= b                      # far root: every origin is inside or on the sphere
            return Hits(disc, None, b)
        t = np.full(n, np.inf, dt)
        obj = np.full(n, -1, np.int16)
        for sh in self.shapes:
            if sh.obj == skip and sh.kind != "sphere":
                continue
            if sh.kind == "sphere":
                # most rays miss a light sphere: the roots are taken only where the discriminant
                # is >= 0, the same operations on those rays alone (``candidate``'s, bit for bit)
                k, tk = self._sphere_hits(sh, o, d, t_eps)
                closer = tk < t[k]
                k = k[closer]
                t[k] = tk[closer]
                obj[k] = sh.obj
                continue
            tk, ok = self.candidate(sh, o, d, t_eps)
            ok &= tk < t
            np.copyto(t, tk, where=ok)
            obj[ok] = sh.obj
        return Hits(t, obj, None)

    def _sphere_disc(self, sh, o, d):
        """(b, c, discriminant) of the rays' quadratic with sphere ``sh``: b = (o - c).d,
        c = |o - c|^2 - r^2 (one number where every ray shares its origin), b^2 - c."""
        oc = o if sh.at0 else o - sh.c
        b = dot(oc, d, np.empty(d.shape[1], self.dt))
        if oc.shape[1] == 1:
            cc = float(oc[:, 0] @ oc[:, 0]) - sh.r2
        else:
            cc = dot(oc, oc, np.empty(d.shape[1], self.dt))
            cc -= sh.r2
        disc = np.multiply(b, b)
        disc -= cc
        return b, cc, disc

    def _sphere_hits(self, sh, o, d, t_eps):
        """(indices, t) of the rays that hit sphere ``sh`` at t > t_eps: :meth:`candidate`'s roots,
        computed where the discriminant is >= 0 only."""
        b, cc, disc = self._sphere_disc(sh, o, d)
        k = np.flatnonzero(disc >= 0)
        eps = t_eps if np.ndim(t_eps) == 0 else t_eps[k]
        tk = _sphere_roots(b[k], disc[k], cc, eps)
        ok = tk > eps
        return k[ok], tk[ok]

    def candidate(self, sh, o, d, t_eps, tmax=None):
        """Ray parameter of the hit with one shape and whether it is one (t_eps < t < tmax)."""
        n = d.shape[1]
        kind = sh.kind
        if kind == "sphere":
            b, cc, disc = self._sphere_disc(sh, o, d)
            ok = disc >= 0
            tk = _sphere_roots(b, disc, cc, t_eps)
            ok &= tk > t_eps
        else:
            num = sh.nc - lin(o, sh.n)    # one number when all rays share an origin
            tk = lin(d, sh.n)
            np.divide(num, tk, out=tk)
            ok = tk > t_eps
        if tmax is not None:
            ok &= tk < tmax
        if kind == "rect":
            for a, ca in ((sh.a0, sh.c0), (sh.a1, sh.c1)):
                s = lin(d, a)                 # (o + t d - c) . a = o.a - c.a + t d.a
                s *= tk
                oa = lin(o, a)
                if oa.size == 1:
                    s += float(oa[0]) - ca
                else:
                    oa -= ca
                    s += oa
                ok &= s >= 0
                ok &= s <= 1
        elif kind == "disk":
            q = d * tk
            q += o
            q -= sh.c[:, None]
            s = dot(q, q, np.empty(n, self.dt))
            ok &= s <= sh.r2
        return tk, ok

    def normals(self, obj, p, k0):
        """Geometric normals (3, n) at hit points p of objects obj (None: every path hit object k0).
        Where every path hit one flat object the normal is one column (3, 1), which every use
        broadcasts: no (3, n) block is written, and a dot product with it reads three rows, not six
        (a caller that changes some paths' normals makes its own block first)."""
        if obj is None:
            sh = next(sh for sh in self.shapes if sh.obj == k0)
            if sh.kind != "sphere":
                return sh.n[:, None].copy()
        n = np.empty_like(p)
        for sh in self.shapes:
            k = sh.obj
            if obj is not None:
                sel = np.flatnonzero(obj == k)
                if sel.size == 0:
                    continue
            elif k != k0:
                continue
            if sh.kind == "sphere":
                s = -1.0 / sh.r if sh.inward else 1.0 / sh.r
                if obj is None:
                    np.multiply(p if sh.at0 else p - sh.c, s, out=n)
                else:
                    n[:, sel] = (p.take(sel, axis=1) - sh.c) * s
            else:
                nk = sh.n
                if obj is None:
                    n[:] = nk[:, None]
                else:
                    for i in range(3):
                        n[i][sel] = nk[i]
        return n

    def occluders(self, li, k0):
        """Shapes that can block a shadow ray to light li from points on object k0 (None: any).
        Not the light itself (convex, and only front-facing points are connected), nor
        a flat surface the shading points all lie on."""
        key = (li, k0)
        if key not in self._occluder_cache:
            own = self.lights[li].obj
            self._occluder_cache[key] = [sh for sh in self.shapes
                                         if sh.obj != own and not (sh.obj == k0 and sh.kind != "sphere")]
        return self._occluder_cache[key]

    def occluded(self, o, y, shapes):
        """Whether the segment from o to light point y (both (3, n)) is blocked by one of ``shapes``."""
        v = y - o
        dist = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        v /= dist
        dist *= self.shrink
        blocked = np.zeros(o.shape[1], bool)
        for sh in shapes:
            blocked |= self.candidate(sh, o, v, 0.0, dist)[1]
        return blocked
