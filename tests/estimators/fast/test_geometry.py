"""The fast kernel's closest hits against a per-shape reference: :meth:`Geometry.intersect` takes
a sphere's roots only where its discriminant is >= 0 (most rays miss a light sphere), and must
give the hits :meth:`Geometry.candidate` gives ray by ray, bit for bit. The catalogue's scenes
cannot tell: no ray there meets a plane before a sphere, nor starts inside a sphere that is not the
enclosure, so both planted faults (no far root, no nearer-hit test) pass the kernel's statistical
tests and fail this one; the far root is also checked apart from the roots' code the reference shares."""
import numpy as np
import pytest

from analytic_scenes.model import AreaEmitter, Black, Camera, Disk, Lambertian, Object, Rectangle, Scene, Sphere
from estimators.compiled import compile_scene
from estimators.fast.geometry import Geometry


def _scene():
    light = AreaEmitter(radiance=(1.0, 1.0, 1.0))
    return Scene(camera=Camera(origin=(0.0, -6.0, 1.0), target=(0.0, 0.0, 0.5), up=(0.0, 0.0, 1.0)),
                 objects=(Object(Rectangle(corner=(-2.0, -2.0, 0.0), edge0=(4.0, 0.0, 0.0), edge1=(0.0, 4.0, 0.0)),
                                 Lambertian((0.5, 0.5, 0.5))),
                          Object(Sphere(center=(0.0, 0.0, 1.0), radius=0.5), Black(), light),
                          Object(Sphere(center=(1.0, 1.0, -0.5), radius=0.8), Lambertian((0.3, 0.3, 0.3))),
                          Object(Disk(center=(0.0, 0.0, 2.5), normal=(0.0, 0.0, -1.0), radius=1.0), Black(), light)))


def _reference(geo, o, d, t_eps):
    """The closest hit by the per-shape rule, every shape through ``candidate``."""
    n = d.shape[1]
    t = np.full(n, np.inf, geo.dt)
    obj = np.full(n, -1, np.int16)
    for sh in geo.shapes:
        tk, ok = geo.candidate(sh, o, d, t_eps)
        ok &= tk < t
        np.copyto(t, tk, where=ok)
        obj[ok] = sh.obj
    return t, obj


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("origins", ["one", "many", "inside"])
def test_closest_hits_are_the_per_shape_rule_bit_for_bit(dtype, origins):
    geo = Geometry(compile_scene(_scene()), dtype, 1.0 - 1e-4)
    rng = np.random.default_rng(7)
    n = 20_000
    d = rng.normal(size=(3, n))
    d /= np.linalg.norm(d, axis=0)
    if origins == "one":
        o = np.array([[0.0], [-6.0], [1.0]])
    elif origins == "many":
        o = rng.uniform(-3.0, 3.0, size=(3, n))
    else:                                   # inside the two spheres: their far roots
        o = np.array([[0.0], [0.0], [1.0]]) + rng.uniform(-0.3, 0.3, size=(3, n))
        o[:, n // 2:] = np.array([[1.0], [1.0], [-0.5]]) + rng.uniform(-0.4, 0.4, size=(3, n - n // 2))
    o, d = o.astype(dtype), d.astype(dtype)
    t_eps = 0.0 if origins == "one" else np.where(rng.random(n) < 0.5, 0.0, 1e-4).astype(dtype)
    got = geo.intersect(o, d, t_eps)
    t, obj = _reference(geo, o, d, t_eps)
    assert np.array_equal(got.obj, obj)
    assert np.array_equal(got.t, t)
    hit = {k: int(np.sum(obj == k)) for k in range(4)}
    # every shape is somebody's closest hit (from inside the spheres: their far roots, every time)
    need = (1, 2) if origins == "inside" else (0, 1, 2, 3)
    assert all(hit[k] > 20 for k in need), hit
    assert got.t.dtype == dtype
    # and independently of the roots' shared code (``_sphere_roots``, which the reference above uses
    # too): a ray from inside a sphere always hits something, every sphere hit lies on its sphere
    if origins == "inside":
        inside = np.zeros(n, bool)
        for sh in geo.shapes:
            if sh.kind == "sphere":
                inside |= np.einsum("ij,ij->j", o - sh.c, o - sh.c) < 0.99 * sh.r2
        assert inside.sum() > n // 2 and (got.obj[inside] >= 0).all()
    for sh in geo.shapes:
        if sh.kind != "sphere":
            continue
        on = got.obj == sh.obj
        oo = o if o.shape[1] == 1 else o[:, on]
        q = (oo + got.t[on] * d[:, on]).astype(float) - sh.c.astype(float)
        r = np.sqrt(np.einsum("ij,ij->j", q, q))
        assert np.allclose(r, sh.r, rtol=1e-4 if dtype is np.float32 else 1e-10), (sh.obj, np.abs(r - sh.r).max())
