"""The triangles Cycles renders and a second renderer is given (analytic_scenes.mesh)."""
import math

import numpy as np
import pytest

import analytic_scenes as A
from analytic_scenes.mesh import SEGMENTS, read_ply, tessellate, write_ply
from analytic_scenes.model import Disk, Rectangle, Sphere


def _normals(v, f):
    t = v[f].astype(float)
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), t.mean(1)


@pytest.mark.parametrize("inward", [False, True])
def test_uv_sphere_is_closed_inscribed_and_faces_the_normal_side(inward):
    s = Sphere((0.3, -0.2, 1.0), 0.4, inward)
    v, f = tessellate(s)
    assert v.dtype == np.float32 and f.dtype == np.int32
    assert len(v) == 2 + (SEGMENTS // 2 - 1) * SEGMENTS and len(f) == 2 * SEGMENTS * (SEGMENTS // 2 - 1)
    np.testing.assert_allclose(np.linalg.norm(v - np.asarray(s.center), axis=1), s.radius, rtol=1e-6)
    n, c = _normals(v, f)
    out = np.einsum("ij,ij->i", n, c - np.asarray(s.center))
    assert ((out < 0) if inward else (out > 0)).all()
    # closed: every edge is shared by exactly two faces, once in each direction
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    assert len({tuple(x) for x in e}) == len(e) and {tuple(x) for x in e} == {tuple(x) for x in e[:, ::-1]}
    # the area deficit the README states: about 1e-4 at 256 segments
    deficit = 1 - 0.5 * np.linalg.norm(n, axis=1).sum() / (4 * math.pi * s.radius**2)
    assert 0.5e-4 < deficit < 2e-4


def test_disk_and_rectangle_wind_towards_their_normal():
    d = Disk((0.0, 0.0, 1.5), (0.0, 0.0, -1.0), 0.5)
    v, f = tessellate(d)
    n, _ = _normals(v, f)
    assert (n @ np.asarray(d.normal) > 0).all()
    assert 1 - 0.5 * np.linalg.norm(n, axis=1).sum() / (math.pi * 0.25) == pytest.approx(
        1 - SEGMENTS * math.sin(2 * math.pi / SEGMENTS) / (2 * math.pi), rel=1e-3)
    r = Rectangle((-1.0, -1.0, 2.0), (0.0, 2.0, 0.0), (2.0, 0.0, 0.0))
    v, f = tessellate(r)
    n, _ = _normals(v, f)
    assert (n @ r.normal > 0).all() and 0.5 * np.linalg.norm(n, axis=1).sum() == pytest.approx(4.0)


def test_ply_round_trip_and_bad_segments(tmp_path):
    v, f = tessellate(Sphere((0, 0, 0), 1.0), 16)
    v2, f2 = read_ply(write_ply(tmp_path / "s.ply", v, f))
    assert (v2 == v).all() and (f2 == f).all()
    with pytest.raises(ValueError, match="even number"):
        tessellate(Sphere((0, 0, 0), 1.0), 7)


def _batch_means(spec, scene, mask, seed0):
    from harness.renderers import make_renderer
    r = make_renderer(spec)
    return np.array([r.render(scene, 256, seed0 + k).mean[mask].mean() for k in range(6)])


def _z(a, b):
    return (b.mean() - a.mean()) / math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))


def test_mitsuba_given_the_triangles_renders_what_the_mesh_should(mitsuba_scalar):
    """Mitsuba given the triangles (mesh=256): on the sphere light, the exact sphere's image to the
    1e-4 area deficit (image means of six batches each, by their standard errors); in the closed
    furnace, the closed form, which holds for any enclosure. A mesh facing the wrong way renders
    the light black and the furnace without its emission."""
    e = A.get("sphere-light-plane")
    s = e.scene(8, 8)
    mask = e.reference(s).mask
    exact = _batch_means("mitsuba:path?variant=scalar_rgb", s, mask, 0)
    meshed = _batch_means("mitsuba:path?variant=scalar_rgb&mesh=256", s, mask, 100)
    assert abs(_z(exact, meshed)) < 4.5, (exact.mean(), meshed.mean())
    e = A.get("closed-furnace-0.5")
    s = e.scene(8, 8)
    ref = e.reference(s)
    meshed = _batch_means("mitsuba:path?variant=scalar_rgb&mesh=256", s, ref.mask, 200)
    z = (meshed.mean() - ref.value[ref.mask].mean()) / (meshed.std(ddof=1) / math.sqrt(6))
    assert abs(z) < 4.5, (meshed.mean(), ref.value[ref.mask].mean())
