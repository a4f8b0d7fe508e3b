"""Lights of the fast kernel: each area light's geometry as a named tuple in
the kernel's dtype, light sampling (by area, or by the cone a sphere subtends)
and the pdf with which light sampling would have chosen a BSDF hit.

Sampling and the hit pdf decide inside/outside of a sphere light with one
predicate, ``tracer.cone_sampled``: two different tests disagree for points on
the sphere itself and break the MIS weights.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import sampling as S
from ..compiled import Light
from ..tracer import cone_sampled
from .rows import dot, lin
from .sampling import Sampler, renorm

__all__ = ["SphereLight", "RectLight", "DiskLight", "LightSampler", "light_geometry"]


class SphereLight(NamedTuple):
    kind: str            # "sphere"
    c: np.ndarray        # centre (3,)
    r: float
    inward: bool
    area: float
    off_origin: bool     # centre away from the origin
    cone: bool           # sampled by solid angle from outside


class RectLight(NamedTuple):
    kind: str            # "rectangle"
    c: np.ndarray        # corner
    e0: np.ndarray
    e1: np.ndarray
    n: np.ndarray
    area: float
    cone: bool = False


class DiskLight(NamedTuple):
    kind: str            # "disk"
    c: np.ndarray
    n: np.ndarray
    r: float
    t: np.ndarray        # tangent frame of the disk
    b: np.ndarray
    area: float
    cone: bool = False


def light_geometry(C, lt: Light, sphere_sampling: str, dt):
    """The named geometry of area light ``lt`` (arrays in dtype ``dt``)."""
    k = lt.shape
    if lt.kind == "sphere":
        c = C.sph_c[k]
        return SphereLight("sphere", c.astype(dt), float(C.sph_r[k]), bool(C.sph_in[k]), lt.area,
                           bool(np.any(c)), sphere_sampling == "solid_angle" and not C.sph_in[k])
    if lt.kind == "rectangle":
        return RectLight("rectangle", *(x.astype(dt) for x in (C.rect_c[k], C.rect_e0[k], C.rect_e1[k], C.rect_n[k])),
                         lt.area)
    t, b = S.frame_from_normal(C.disk_n[k][None, :])
    return DiskLight("disk", C.disk_c[k].astype(dt), C.disk_n[k].astype(dt), float(C.disk_r[k]), t[0].astype(dt),
                     b[0].astype(dt), lt.area)


class LightSampler:
    """Light sampling for one estimator configuration: ``pmf`` the pick probabilities,
    ``enclosure`` whether the scene is one inward sphere around the camera."""

    def __init__(self, C, cfg, sampler: Sampler, pmf, enclosure: bool):
        self.cfg, self.sampler, self.pmf, self.enclosure = cfg, sampler, pmf, enclosure
        self.dt = sampler.dt
        self.light_data = [light_geometry(C, lt, cfg.sphere_sampling, self.dt) for lt in C.lights]
        self.any_cone = any(Ld.cone for Ld in self.light_data)

    def pdf_at_hit(self, li, o, t, cos_y):
        """p_l per steradian, times the pick probability, with which light sampling at o
        would have chosen the hit at distance t (|cos| cos_y at the light)."""
        Ld = self.light_data[li]
        pick = float(self.pmf[li]) if self.cfg.fault != "mis-ignores-pick" else 1.0   # Python float: a
        # NumPy float64 scalar would run the in-place product below in float64 for float32 arrays
        pa = t * t
        pa *= pick / Ld.area
        pa /= cos_y
        if Ld.cone:
            c = Ld.c
            dc2 = (o[0] - c[0]) ** 2 + (o[1] - c[1]) ** 2 + (o[2] - c[2]) ** 2
            out = cone_sampled(dc2, Ld.r, Ld.inward, self.cfg)     # the one predicate sampling uses
            if out.any():
                cos_max = np.sqrt(np.maximum(0.0, 1.0 - Ld.r ** 2 / np.where(out, dc2, 1.0)))
                p_cone = pick / (S.TWO_PI * np.maximum(1.0 - cos_max, 1e-300))
                pa = np.where(out, p_cone, pa).astype(self.dt)
        return pa

    def sample(self, Ld, p, u1, u2):
        """A point y (3, n) on light Ld seen from p, the unit direction wi to it, and 1 / p_l
        (p_l per steradian, without the pick probability; 0 where y sends nothing to p)."""
        if Ld.kind == "sphere" and Ld.cone:
            return self.sample_sphere_cone(Ld, p, u1, u2)
        return self.sample_area(Ld, p, u1, u2)

    def sample_area(self, Ld, p, u1, u2):
        """``sample`` by area: 1 / p_l = max(cos_y, 0) A / d^2."""
        y, wi, cos_y = self.area_point(Ld, p, u1, u2)
        n = p.shape[1]
        d2 = dot(wi, wi, np.empty(n, self.dt))
        inv = np.sqrt(d2)
        np.reciprocal(inv, out=inv)
        wi *= inv
        cos_y *= inv
        np.maximum(cos_y, 0.0, out=cos_y)
        cos_y *= Ld.area
        cos_y /= d2
        return y, wi, cos_y

    def area_point(self, Ld, p, u1, u2):
        """A point y uniform on the area of light Ld, v = y - p and cos_y |v| (signed: > 0
        where y faces p), for the kinds sampled by area."""
        dt = self.dt
        n = p.shape[1]
        if Ld.kind == "sphere":
            s = self.sampler.unit_sphere(u1, u2, unit=False)      # the outward normal at y, times 1/k
            # in float64 the renormalisation k enters y's radius and cos_y, not s itself
            k = renorm(s) if dt is np.float64 else None
            if k is None:
                # (a copy when r = 1: y is moved off the origin below, s must stay the normal)
                y = s * Ld.r if Ld.r != 1.0 else (s.copy() if Ld.off_origin else s)
            else:
                y = s * (k * Ld.r if Ld.r != 1.0 else k)
            if Ld.off_origin:
                y += Ld.c[:, None]
            v = y - p
            cyd = dot(s, v, np.empty(n, dt))
            if k is not None:
                cyd *= k
            if not Ld.inward:
                np.negative(cyd, out=cyd)
            return y, v, cyd
        y = np.empty((3, n), dt)
        if Ld.kind == "rectangle":
            for i in range(3):
                np.multiply(u1, Ld.e0[i], out=y[i])
                y[i] += u2 * Ld.e1[i]
                y[i] += Ld.c[i]
        else:
            rr = np.sqrt(u1, dtype=dt)            # (u1 may be float32 in a float64 kernel)
            rr *= Ld.r
            c, s = self.sampler.cos_sin(u2)
            c *= rr
            s *= rr
            for i in range(3):
                np.multiply(c, Ld.t[i], out=y[i])
                y[i] += s * Ld.b[i]
                y[i] += Ld.c[i]
        v = y - p
        cyd = lin(v, -Ld.n)
        return y, v, cyd

    def area_terms(self, Ld, p, n, u1, u2):
        """For a point y sampled by area on light Ld from points p with normals n: y, n.v,
        cos_y |v| (signed as in ``area_point``) and 1 / |v|^2, v = y - p. (In the enclosure's chord
        mode these terms are constants: ``FastTracer._nee``.)"""
        y, v, cyd = self.area_point(Ld, p, u1, u2)
        m = v.shape[1]
        nv = dot(v, n, np.empty(m, self.dt))
        inv2 = dot(v, v, np.empty(m, self.dt))
        np.reciprocal(inv2, out=inv2)
        return y, nv, cyd, inv2

    def sample_sphere_cone(self, Ld, p, u1, u2):
        """Uniform in the cone a sphere light subtends from p, for p outside it (the predicate
        of ``tracer.cone_sampled``); points on or in it sample its area."""
        dt = self.dt
        c, r = Ld.c[:, None], Ld.r
        vc = c - p
        dc2 = vc[0] * vc[0] + vc[1] * vc[1] + vc[2] * vc[2]
        out = cone_sampled(dc2, r, Ld.inward, self.cfg)
        dc = np.sqrt(dc2)
        axis = vc / np.maximum(dc, 1e-30)
        cos_max = np.sqrt(np.maximum(0.0, 1.0 - (r / np.maximum(dc, r)) ** 2))
        z = 1.0 - u1 * (1.0 - cos_max)
        rad = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        cph, sph = self.sampler.cos_sin(u2)
        x, yl = rad * cph, rad * sph
        # frame about the axis (Duff et al. 2017)
        sign = np.where(axis[2] >= 0, 1.0, -1.0).astype(dt)
        a = -1.0 / (sign + axis[2])
        b = axis[0] * axis[1] * a
        wi = np.stack([x * (1.0 + sign * axis[0] ** 2 * a) + yl * b + z * axis[0],
                       x * (sign * b) + yl * (sign + axis[1] ** 2 * a) + z * axis[1],
                       x * (-sign * axis[0]) + yl * (-axis[1]) + z * axis[2]]).astype(dt)
        oc = p - c
        b2 = oc[0] * wi[0] + oc[1] * wi[1] + oc[2] * wi[2]
        disc = np.maximum(b2 * b2 - (dc2 - r * r), 0.0)
        dist = (-b2 - np.sqrt(disc)).astype(dt)
        inv_pl = (S.TWO_PI * (1.0 - cos_max)).astype(dt) * out
        y = wi * dist
        y += p
        if not out.all():
            yA, wA, iA = self.sample_area(Ld, p, u1, u2)
            sel = out[None, :]
            y, wi, inv_pl = np.where(sel, y, yA), np.where(sel, wi, wA), np.where(out, inv_pl, iA)
        return y, wi, inv_pl
