"""An example of testing your own renderer with furnace: copy this file into your
repository's tests and replace ``render`` with a call into your renderer.

The renderer here is a small but complete path tracer written outside furnace: spheres with
Lambertian surfaces and diffuse emission, a constant environment, a pinhole camera with a box
pixel filter, cosine-weighted (or uniform) hemisphere sampling and Russian roulette. It reads
furnace's scene model (``analytic_scenes.Scene``; the same content as ``furnace export
--format json``) and returns per-pixel means and second moments as a ``harness.Batch``
(an (H, W, 3) array of means alone is accepted too; moments let the harness test the variance).

Run:  pytest example_test_renderer.py      (furnace's pytest plugin is registered on install)
"""
import functools

import numpy as np
import pytest

from furnace.testing import assert_converges, assert_unbiased, assert_variance
from harness import Batch

DIVIDE_BY_SURVIVAL = True      # Russian roulette must divide by the survival probability


def _hit_spheres(scene, o, d):
    """Nearest sphere hit: distance t (inf on a miss) and the object's index."""
    t_best, idx = np.full(len(o), np.inf), np.full(len(o), -1)
    for k, obj in enumerate(scene.objects):
        c, r = np.asarray(obj.shape.center), obj.shape.radius
        oc = o - c
        b = np.einsum("ij,ij->i", oc, d)
        disc = b * b - (np.einsum("ij,ij->i", oc, oc) - r * r)
        sq = np.sqrt(np.maximum(disc, 0.0))
        t = np.where(-b - sq > 1e-7, -b - sq, np.where(-b + sq > 1e-7, -b + sq, np.inf))
        t = np.where(disc >= 0, t, np.inf)
        closer = t < t_best
        t_best, idx = np.where(closer, t, t_best), np.where(closer, k, idx)
    return t_best, idx


def _hemisphere(n, rng, sampling):
    """Directions about the normals n (N, 3) and their weight f cos / pdf per unit albedo."""
    u1, u2 = rng.random(len(n)), rng.random(len(n))
    if sampling == "cosine":
        r, z = np.sqrt(u1), np.sqrt(1.0 - u1)
        weight = np.ones(len(n))                       # (albedo/pi) cos / (cos/pi)
    else:
        z = u1
        r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        weight = 2.0 * z                               # (albedo/pi) cos / (1/(2 pi))
    phi = 2.0 * np.pi * u2
    a = np.where(np.abs(n[:, :1]) > 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    t = np.cross(n, a)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    b = np.cross(n, t)
    d = (r * np.cos(phi))[:, None] * t + (r * np.sin(phi))[:, None] * b + z[:, None] * n
    return d, weight


def render(scene, spp, seed, sampling="cosine", roulette=True):
    cam = scene.camera
    H, W = cam.height, cam.width
    rng = np.random.default_rng(seed)
    rows, cols = np.divmod(np.repeat(np.arange(H * W), spp), W)
    d = cam.directions(rows, cols, rng.random(len(rows)), rng.random(len(rows)))   # box filter
    o = np.broadcast_to(np.asarray(cam.origin, float), d.shape).copy()
    L, beta = np.zeros((len(d), 3)), np.ones((len(d), 3))
    alive = np.arange(len(d))
    env = np.asarray(scene.environment.radiance if scene.environment else (0.0, 0.0, 0.0))
    while alive.size:
        t, k = _hit_spheres(scene, o[alive], d[alive])
        miss = k < 0
        L[alive[miss]] += beta[alive[miss]] * env
        alive, t, k = alive[~miss], t[~miss], k[~miss]
        p = o[alive] + t[:, None] * d[alive]
        next_alive = []
        for j, obj in enumerate(scene.objects):
            sel = k == j
            ids, pj = alive[sel], p[sel]
            n = (pj - np.asarray(obj.shape.center)) / obj.shape.radius
            n = -n if obj.shape.inward else n                         # the front side's normal
            front = np.einsum("ij,ij->i", d[ids], n) < 0
            if obj.emitter is not None:
                L[ids[front]] += beta[ids[front]] * np.asarray(obj.emitter.radiance)
            albedo = np.asarray(getattr(obj.material, "albedo", (0.0, 0.0, 0.0)), float)
            q = float(albedo.max()) if roulette else 1.0    # (without roulette: open scenes only)
            survive = ids[front & (rng.random(len(ids)) < q)] if albedo.max() > 0 else ids[:0]
            nf = n[np.isin(ids, survive)]
            new_d, w = _hemisphere(nf, rng, sampling)
            beta[survive] *= albedo * (w / q if DIVIDE_BY_SURVIVAL else w)[:, None]
            d[survive], o[survive] = new_d, pj[np.isin(ids, survive)] + 1e-6 * nf
            next_alive.append(survive)
        alive = np.concatenate(next_alive) if next_alive else alive[:0]
    per_px = L.reshape(H * W, spp, 3)
    return Batch(mean=per_px.mean(1).reshape(H, W, 3), second_moment=(per_px ** 2).mean(1).reshape(H, W, 3),
                 spp=spp, seed=seed)


@pytest.mark.furnace_scenes("closed-furnace-0.5", "closed-furnace-0.9", "open-furnace-diffuse")
def test_unbiased(furnace_scene, furnace_store):
    assert_unbiased(render, furnace_scene, store=furnace_store, independent_pixels=True)


def test_error_falls_as_one_over_root_n(furnace_store):
    assert_converges(render, "closed-furnace-0.5", store=furnace_store)


def test_uniform_sampling_has_the_variance_theory_gives():
    uniform = functools.partial(render, sampling="uniform", roulette=False)
    assert_variance(uniform, "open-furnace-diffuse", expected="uniform-nrr")


def test_cosine_sampling_with_roulette_has_the_variance_theory_gives():
    assert_variance(render, "closed-furnace-0.9", expected="brdf-rr-albedo")
