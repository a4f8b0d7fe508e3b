"""Triangle meshes of the scene model's shapes, for renderers that mesh them (Cycles), and the same
triangles for a second renderer (Mitsuba's ``ply`` shape) so that a two-sample comparison sees one
geometry.

A sphere is a UV sphere of ``segments`` around and ``segments / 2`` rings (fans at the poles,
each band's planar quads split into two triangles), a disk a fan of ``segments`` triangles, a
rectangle two triangles; every vertex lies on the exact shape, and faces wind counter-clockwise
seen from the side the shape's normal points to (out of a sphere, into an ``inward`` one; a
disk's or rectangle's own normal, ``edge0 x edge1``). Positions are float32, as both renderers
store them, so the file is the geometry.

What meshing does to a closed form: the inscribed polyhedron lacks area (a UV sphere of 256
segments about 1e-4 of it: a 256-gon keeps n sin(2 pi / n) / (2 pi) = 1 - 1.0e-4 of the circle),
so the irradiance from a meshed light and the answers of scenes lit by one differ by about that;
a closed enclosure of uniform emission and albedo keeps L = Le / (1 - rho), and a convex object
in a uniform environment keeps its answer at every point it shows (flat shading).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .export import _frame
from .model import Disk, Rectangle, Sphere

__all__ = ["SEGMENTS", "tessellate", "write_ply", "read_ply", "write_scene"]

SEGMENTS = 256
"""Segments around a sphere or disk (a sphere has half as many rings)."""


def _uv_sphere(center, radius, segments, inward):
    rings = segments // 2
    theta = math.pi * np.arange(1, rings) / rings                       # (rings - 1) latitudes
    phi = 2 * math.pi * np.arange(segments) / segments
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    shape = (len(theta), len(phi))
    ring = np.stack([st * np.cos(phi)[None, :], st * np.sin(phi)[None, :], np.broadcast_to(ct, shape)], -1)
    unit = np.concatenate([[[0.0, 0.0, 1.0]], ring.reshape(-1, 3), [[0.0, 0.0, -1.0]]])
    v = np.asarray(center, float) + radius * unit
    top, bottom = 0, len(unit) - 1

    def idx(r, s):
        return 1 + r * segments + (s % segments)
    faces = []
    for s in range(segments):                                            # counter-clockwise seen from outside
        faces.append((top, idx(0, s), idx(0, s + 1)))
        faces.append((bottom, idx(rings - 2, s + 1), idx(rings - 2, s)))
        for r in range(rings - 2):
            a, b, c, d = idx(r, s), idx(r + 1, s), idx(r + 1, s + 1), idx(r, s + 1)
            faces += [(a, b, c), (a, c, d)]
    f = np.asarray(faces, np.int32)
    if inward:
        f = f[:, ::-1]
    return v, f


def _disk(center, normal, radius, segments):
    t, b, _ = _frame(normal)
    phi = 2 * math.pi * np.arange(segments) / segments
    rim = np.asarray(center, float) + radius * (np.cos(phi)[:, None] * t + np.sin(phi)[:, None] * b)
    v = np.concatenate([[np.asarray(center, float)], rim])
    f = np.asarray([(0, 1 + j, 1 + (j + 1) % segments) for j in range(segments)], np.int32)
    return v, f          # t x b = n: counter-clockwise seen from the normal's side


def tessellate(shape, segments: int = SEGMENTS) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3) float32, triangles (M, 3) int32) of a Sphere, Disk or Rectangle."""
    if segments < 8 or segments % 2:
        raise ValueError(f"mesh segments must be an even number >= 8, got {segments!r}")
    if isinstance(shape, Sphere):
        v, f = _uv_sphere(shape.center, shape.radius, segments, shape.inward)
    elif isinstance(shape, Disk):
        v, f = _disk(shape.center, shape.normal, shape.radius, segments)
    elif isinstance(shape, Rectangle):
        c, e0, e1 = (np.asarray(x, float) for x in (shape.corner, shape.edge0, shape.edge1))
        v = np.stack([c, c + e0, c + e0 + e1, c + e1])
        f = np.asarray([(0, 1, 2), (0, 2, 3)], np.int32)
    else:
        raise ValueError(f"no mesh for shape {type(shape).__name__}")
    return v.astype(np.float32), f


def write_ply(path, vertices, faces) -> Path:
    """A binary little-endian PLY of float32 positions and int32 triangles (Mitsuba's ``ply`` reads it;
    so does :func:`read_ply` and the Cycles worker)."""
    v = np.ascontiguousarray(vertices, "<f4")
    f = np.ascontiguousarray(faces, "<i4")
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    rows = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rows["n"], rows["i"] = 3, f
    p = Path(path)
    p.write_bytes(head.encode("ascii") + v.tobytes() + rows.tobytes())
    return p


def read_ply(path) -> tuple[np.ndarray, np.ndarray]:
    """What :func:`write_ply` wrote."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    head = data[:end].decode("ascii").split("\n")
    nv = int(next(x for x in head if x.startswith("element vertex")).split()[-1])
    nf = int(next(x for x in head if x.startswith("element face")).split()[-1])
    v = np.frombuffer(data, "<f4", 3 * nv, end).reshape(nv, 3)
    rows = np.frombuffer(data, [("n", "u1"), ("i", "<i4", (3,))], nf, end + 12 * nv)
    if not (rows["n"] == 3).all():
        raise ValueError(f"{path}: not a triangle mesh")
    return v.copy(), rows["i"].copy()



def write_scene(scene, folder, segments: int = SEGMENTS, exact=()) -> list:
    """A PLY file in ``folder`` per object of ``scene`` (named by the scene's hash), or None for an
    object whose shape is one of the types in ``exact`` (a renderer that has that shape exactly)."""
    key = hash(scene) & 0xFFFFFFFF
    out = []
    for i, o in enumerate(scene.objects):
        if isinstance(o.shape, tuple(exact)):
            out.append(None)
            continue
        v, f = tessellate(o.shape, segments)
        out.append(str(write_ply(Path(folder) / f"mesh-{key:08x}-{i}.ply", v, f)))
    return out
