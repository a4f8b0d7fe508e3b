"""Per-pixel references from a closed-form radiance along camera rays.

A catalogue entry supplies ``shade(origins, directions) -> (radiance (N,3),
label (N,))`` where ``label`` names the smooth region a ray lands in (which
object, or the background). For the ``center`` measurement the reference is
the radiance along the pixel-centre ray. For ``box`` it is the average over
the pixel footprint, integrated by tensor Gauss-Legendre quadrature; a pixel
whose footprint straddles a region boundary (labels differ on a lattice that
includes the footprint's edges) is masked out, because quadrature of a
discontinuous integrand is not exact.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .closed_forms import gauss_legendre
from .filters import FilterError, PixelFilter, parse_filter
from .model import Camera, Rectangle, Disk, Scene, Sphere

__all__ = ["Reference", "pixel_reference", "first_hit"]


@dataclass(frozen=True)
class Reference:
    """Expected pixel values and where they are exact.

    ``value`` (H, W, 3) expected value of the pixel measurement; ``mask``
    (H, W) bool, True where ``value`` is exact; ``variance`` (H, W, 3) or
    None, the per-sample variance of a named estimator where known.
    """

    value: np.ndarray
    mask: np.ndarray
    measurement: str
    variance: np.ndarray | None = None


def first_hit(scene: Scene, o: np.ndarray, d: np.ndarray):
    """Nearest intersection of rays with the scene's objects (reference-side,
    deliberately independent of the tracer). Returns (t, index), index -1 on miss."""
    n = len(o)
    t_best = np.full(n, np.inf)
    idx = np.full(n, -1, dtype=np.int64)
    for k, obj in enumerate(scene.objects):
        s = obj.shape
        if isinstance(s, Sphere):
            oc = o - np.asarray(s.center)
            b = np.einsum("ij,ij->i", oc, d)
            c = np.einsum("ij,ij->i", oc, oc) - s.radius**2
            disc = b * b - c
            ok = disc >= 0
            sq = np.sqrt(np.where(ok, disc, 0.0))
            t0, t1 = -b - sq, -b + sq
            t = np.where(t0 > 1e-9, t0, np.where(t1 > 1e-9, t1, np.inf))
            t = np.where(ok, t, np.inf)
        elif isinstance(s, Rectangle):
            nrm = np.cross(s.edge0, s.edge1)
            den = d @ nrm
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ((np.asarray(s.corner) - o) @ nrm) / den
            p = o + t[:, None] * d - np.asarray(s.corner)
            e0, e1 = np.asarray(s.edge0), np.asarray(s.edge1)
            g = np.array([[e0 @ e0, e0 @ e1], [e0 @ e1, e1 @ e1]])
            st = np.linalg.solve(g, np.stack([p @ e0, p @ e1]))
            inside = (st[0] >= 0) & (st[0] <= 1) & (st[1] >= 0) & (st[1] <= 1)
            t = np.where(inside & (t > 1e-9) & np.isfinite(t), t, np.inf)
        elif isinstance(s, Disk):
            nrm = np.asarray(s.normal)
            den = d @ nrm
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ((np.asarray(s.center) - o) @ nrm) / den
            p = o + t[:, None] * d - np.asarray(s.center)
            inside = np.einsum("ij,ij->i", p, p) <= s.radius**2
            t = np.where(inside & (t > 1e-9) & np.isfinite(t), t, np.inf)
        else:  # pragma: no cover - the model refuses other shapes
            raise TypeError(s)
        closer = t < t_best
        t_best = np.where(closer, t, t_best)
        idx = np.where(closer, k, idx)
    return t_best, idx


Shade = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _rays(camera: Camera, rows, cols, u, v):
    d = camera.directions(rows, cols, u, v)
    o = np.broadcast_to(np.asarray(camera.origin, float), d.shape).copy()
    return o, d


def pixel_reference(camera: Camera, shade: Shade, measurement: str = "box", *,
                    order: int = 6, lattice: int = 9) -> Reference:
    """Reference image for ``measurement``: "center", "box", or a pixel filter (a
    :class:`~analytic_scenes.filters.PixelFilter` or its written form, e.g. "gaussian:0.5").

    ``order`` Gauss-Legendre nodes per axis over the footprint; ``lattice``
    points per axis (edges included) at which region labels are compared.
    """
    H, W = camera.height, camera.width
    rows, cols = np.divmod(np.arange(H * W), W)
    if measurement == "center":
        o, d = _rays(camera, rows, cols, np.full(H * W, 0.5), np.full(H * W, 0.5))
        val, _ = shade(o, d)
        return Reference(val.reshape(H, W, 3), np.ones((H, W), bool), "center")
    if measurement != "box":
        try:
            f = parse_filter(measurement)
        except FilterError as e:
            raise ValueError(f"measurement must be 'center', 'box' or a pixel filter: {e}") from None
        if f.kind != "box" or f.border != "film":
            return _filtered(camera, shade, f, order)
    x, w = gauss_legendre(order, 0.0, 1.0)
    uu, vv = np.meshgrid(x, x, indexing="ij")
    ww = np.outer(w, w).reshape(-1)
    q = len(ww)
    r = np.repeat(rows, q)
    c = np.repeat(cols, q)
    o, d = _rays(camera, r, c, np.tile(uu.reshape(-1), H * W), np.tile(vv.reshape(-1), H * W))
    val, lab_q = shade(o, d)
    value = np.einsum("pqc,q->pc", val.reshape(H * W, q, 3), ww)
    lx = np.linspace(0.0, 1.0, lattice)
    lu, lv = np.meshgrid(lx, lx, indexing="ij")
    ql = lattice * lattice
    o, d = _rays(camera, np.repeat(rows, ql), np.repeat(cols, ql),
                 np.tile(lu.reshape(-1), H * W), np.tile(lv.reshape(-1), H * W))
    _, lab = shade(o, d)
    lab = np.concatenate([lab.reshape(H * W, ql), lab_q.reshape(H * W, q)], axis=1)
    mask = np.all(lab == lab[:, :1], axis=1)
    return Reference(value.reshape(H, W, 3), mask.reshape(H, W), "box")


def _filtered(camera: Camera, shade: Shade, f: PixelFilter, order: int, lattice: int = 5) -> Reference:
    """The filter-weighted pixel measurement (see :mod:`analytic_scenes.filters`): the film (grown
    by the radius for an ``open`` support) cut into half-pixel cells, so that the kinks of filters
    whose radius is a multiple of 1/2 fall on cell edges; ``order`` Gauss-Legendre nodes per cell
    and axis; the filter is separable, so every pixel's weighted sum is two matrix products over
    one grid of radiance. A pixel is exact (masked in) where every cell its support touches lies in
    one smooth region (labels equal on a ``lattice`` per cell, edges included, and at the nodes)."""
    H, W = camera.height, camera.width
    R = f.radius
    pad = 0 if f.border == "film" else int(math.ceil(R))
    sub = 2
    nx, ny = (W + 2 * pad) * sub, (H + 2 * pad) * sub
    g, gw = gauss_legendre(order, 0.0, 1.0 / sub)

    def axis(n, pts):
        return (-pad + np.arange(n)[:, None] / sub + pts[None, :]).reshape(-1)

    X, Y = axis(nx, g), axis(ny, g)
    WX, WY = np.tile(gw, nx), np.tile(gw, ny)

    def radiance(xs, ys):
        yy, xx = np.meshgrid(ys, xs, indexing="ij")
        z = np.zeros(yy.size, dtype=np.int64)
        o, d = _rays(camera, z, z, xx.reshape(-1), yy.reshape(-1))
        return shade(o, d)

    val, lab_n = radiance(X, Y)
    L = val.reshape(len(Y), len(X), 3)
    Fx = WX[None, :] * f.weight(X[None, :] - (np.arange(W)[:, None] + 0.5))      # (W, NX)
    Fy = WY[None, :] * f.weight(Y[None, :] - (np.arange(H)[:, None] + 0.5))      # (H, NY)
    num = np.einsum("ib,bac,ja->ijc", Fy, L, Fx)
    den = Fy.sum(1)[:, None] * Fx.sum(1)[None, :]
    value = num / den[..., None]
    # region labels per cell: one label, or -2 where the cell straddles a boundary
    lx = np.linspace(0.0, 1.0 / sub, lattice)
    _, lab_l = radiance(axis(nx, lx), axis(ny, lx))
    cells = np.concatenate([lab_l.reshape(ny, lattice, nx, lattice).transpose(0, 2, 1, 3).reshape(ny, nx, -1),
                            lab_n.reshape(ny, order, nx, order).transpose(0, 2, 1, 3).reshape(ny, nx, -1)], axis=2)
    uniform = np.all(cells == cells[:, :, :1], axis=2)
    cell_label = np.where(uniform, cells[:, :, 0], -2)
    mask = np.zeros((H, W), bool)
    for i in range(H):
        y0, y1 = _cell_span(i + 0.5, R, pad, sub, ny)
        for j in range(W):
            x0, x1 = _cell_span(j + 0.5, R, pad, sub, nx)
            block = cell_label[y0:y1, x0:x1]
            mask[i, j] = block.size > 0 and block[0, 0] != -2 and bool(np.all(block == block[0, 0]))
    return Reference(value, mask, f.text)


def _cell_span(c: float, R: float, pad: int, sub: int, n: int) -> tuple[int, int]:
    """The half-open range of cells whose interior meets the support (c - R, c + R)."""
    lo = int(math.floor((c - R + pad) * sub + 1e-9))
    hi = int(math.ceil((c + R + pad) * sub - 1e-9))
    return max(lo, 0), min(hi, n)
