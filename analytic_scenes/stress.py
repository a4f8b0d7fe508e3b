"""Stress families: parameter sweeps to the numerical edges, each with its closed form.

A family is generated from the scene model (one builder, one parameter), and
its closed form is read off the built scene, not typed in per value: the
light-over-plane answers evaluate the irradiance formulas at the scene's own
light geometry, the closed furnace's at its own albedo. A member is named
``stress:FAMILY@VALUE`` and is found by ``analytic_scenes.get`` like a
catalogue scene (it is not listed in the catalogue).

Why each family breaks renderers is in its ``why``; ``furnace stress --list``
prints them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from . import closed_forms as cf
from .catalogue import CLOSED_LE, DISK_LIGHT, SPHERE_LIGHT, AnalyticScene, UnknownSceneError
from .catalogue import _emitted, _furnace, _lossless_radiance, _plane, _plane_camera
from .model import (AreaEmitter, Black, Camera, Dielectric, Disk, Lambertian, Object, Phong, Rectangle,
                    RoughConductor, Scene, Sphere)

__all__ = ["Family", "FAMILIES", "member", "family_names", "transform"]


@dataclass(frozen=True)
class Family:
    name: str
    parameter: str                   # what is swept, with its unit
    values: tuple
    why: str                         # why it breaks renderers
    build: Callable                  # (value, w, h) -> Scene
    radiance: Callable               # the scene-driven closed form (see AnalyticScene.radiance)
    estimators: tuple                # our default estimators for it
    expect: str = ""                 # what theory says about the variance along the sweep
    tags: tuple = ()
    size: int = 12                   # image width and height of its cases
    axis: Callable = lambda v: v     # the variable the variance exponent is fitted against
    axis_name: str = "p"
    options: Callable | None = None  # value -> options of our tracer the sweep sets (not the scene)

    def member_name(self, value) -> str:
        return f"stress:{self.name}@{value:g}"

    def entry(self, value) -> AnalyticScene:
        return AnalyticScene(name=self.member_name(value), summary=f"{self.name}: {self.parameter} = {value:g}",
                             derivation=self.why, build=lambda w, h, v=value: self.build(v, w, h),
                             radiance=self.radiance, default_size=(12, 12), tags=("stress",) + self.tags)


# ------------------------------------------------------------- geometry moves
def _mv(p, s, t):
    return tuple(float(x) for x in np.asarray(p, float) * s + np.asarray(t, float))


def _sv(v, s):
    return tuple(float(x) for x in np.asarray(v, float) * s)


def transform(scene: Scene, scale: float = 1.0, offset=(0.0, 0.0, 0.0)) -> Scene:
    """The scene with every position mapped p -> scale p + offset (camera, shapes); radiances
    unchanged, so every pixel's closed form is unchanged (irradiance from an area light depends
    on angles only). Point lights are refused (their intensity would have to scale)."""
    if scene.point_lights:
        raise ValueError("transform: point lights do not scale with the scene")
    cam = scene.camera
    cam2 = replace(cam, origin=_mv(cam.origin, scale, offset), target=_mv(cam.target, scale, offset))
    objs = []
    for o in scene.objects:
        sh = o.shape
        if isinstance(sh, Sphere):
            sh2 = Sphere(_mv(sh.center, scale, offset), sh.radius * scale, sh.inward)
        elif isinstance(sh, Rectangle):
            sh2 = Rectangle(_mv(sh.corner, scale, offset), _sv(sh.edge0, scale), _sv(sh.edge1, scale))
        else:
            sh2 = Disk(_mv(sh.center, scale, offset), sh.normal, sh.radius * scale)
        objs.append(Object(sh2, o.material, o.emitter))
    return Scene(cam2, tuple(objs), scene.environment, ())


# ------------------------------------------------------------- closed forms
def _plane_lights_radiance(scene, p, n, wo, k):
    """L on the Lambertian plane (object 0) under black area lights wholly above it, from the
    scene's own lights: rho / pi times the sum of their irradiances (spheres: pi Le sin^2 alpha
    cos theta; disks parallel to the plane: the view factor; rectangles: Lambert's polygon
    formula); an emitter's own radiance where a ray sees it."""
    obj = scene.objects[k]
    if k > 0:
        return _emitted(obj, n, wo)
    e = np.zeros((len(p), 3))
    for o in scene.objects[1:]:
        sh, le = o.shape, np.asarray(o.emitter.radiance)
        if isinstance(sh, Sphere):
            e += cf.sphere_light_irradiance(p, n, sh.center, sh.radius, le)
        elif isinstance(sh, Disk):
            c = np.asarray(sh.center)
            h = c[2] - p[:, 2]
            s = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
            e += math.pi * cf.parallel_disk_view_factor(h, s, sh.radius)[:, None] * le[None, :]
        else:
            e += cf.polygon_irradiance(p, n, sh.vertices(), le)
    return np.asarray(scene.objects[0].material.albedo)[None, :] / math.pi * e


def _closed_radiance(scene, p, n, wo, k):
    """Inside an emitting diffuse sphere of albedo rho: L = Le / (1 - rho) everywhere."""
    o = scene.objects[0]
    return np.broadcast_to(np.asarray(o.emitter.radiance) / (1.0 - np.asarray(o.material.albedo)), (len(p), 3))


def _lobe_furnace_radiance(scene, p, n, wo, k):
    """A convex sphere of one glossy lobe in a uniform environment: one bounce, L = Le A(mu_o),
    A the directional albedo of the scene's own lobe (closed_forms: GGX by half-vector
    quadrature, Phong by composite lobe-frame quadrature, both accurate to ~1e-5 at the
    family's extremes)."""
    m = scene.objects[0].material
    kind, param = cf.lobe_albedo_kind(m)
    mu = np.clip(np.einsum("ij,ij->i", n, wo), 0.0, 1.0)
    a = cf.directional_albedo(kind, float(param), mu)
    return a[:, None] * np.asarray(scene.environment.radiance)[None, :]


def _mixture_furnace_radiance(scene, p, n, wo, k):
    """A convex sphere whose material is a mixture of Lambertian and glossy lobes, in a uniform
    environment: one bounce, L = Le sum_i w_i A_i(mu_o) (A = 1 for a white Lambertian)."""
    m = scene.objects[0].material
    mu = np.clip(np.einsum("ij,ij->i", n, wo), 0.0, 1.0)
    a = np.zeros(len(p))
    for c, w in zip(m.components, m.weights):
        if c.kind == "lambertian":
            a += w * c.albedo[0]
        else:
            kind, param = cf.lobe_albedo_kind(c)
            a += w * cf.directional_albedo(kind, float(param), mu)
    return a[:, None] * np.asarray(scene.environment.radiance)[None, :]


# ------------------------------------------------------------- builders
def _sphere_light(radius, center=SPHERE_LIGHT["center"], power_radius=SPHERE_LIGHT["radius"]):
    """A sphere light of the catalogue's power (radiance scaled by (r0 / r)^2)."""
    le = tuple(x * (power_radius / radius) ** 2 for x in SPHERE_LIGHT["radiance"])
    return Object(Sphere(center, radius), Black(), AreaEmitter(le))


def _shrinking_sphere(r, w, h):
    return Scene(_plane_camera(w, h), (_plane(), _sphere_light(r)))


def _shrinking_disk(r, w, h):
    le = tuple(x * (DISK_LIGHT["radius"] / r) ** 2 for x in DISK_LIGHT["radiance"])
    light = Object(Disk(DISK_LIGHT["center"], (0.0, 0.0, -1.0), r), Black(), AreaEmitter(le))
    return Scene(_plane_camera(w, h), (_plane(), light))


RECT_SIDE = 0.6


def _shrinking_rect(side, w, h):
    """A square light of side ``side`` facing down at the catalogue sphere light's centre, at the
    power of a 0.6 x 0.6 square of radiance 4 (radiance scaled by (0.6 / side)^2)."""
    le = tuple(4.0 * (RECT_SIDE / side) ** 2 for _ in range(3))
    c = np.asarray(SPHERE_LIGHT["center"], float)
    corner = tuple(float(x) for x in c - np.array([side / 2, side / 2, 0.0]))
    light = Object(Rectangle(corner, (0.0, side, 0.0), (side, 0.0, 0.0)), Black(), AreaEmitter(le))
    return Scene(_plane_camera(w, h), (_plane(), light))


GRAZING_RADIUS = 0.05


def _touching(gap, w, h):
    """A small sphere light (radius 0.05, the catalogue's power) whose lowest point is ``gap``
    above the plane's centre."""
    r = GRAZING_RADIUS
    return Scene(_plane_camera(w, h), (_plane(), _sphere_light(r, (0.0, 0.0, r + gap))))


def _horizon(height, w, h):
    """The catalogue's sphere light moved to the plane's far edge and lowered: most of the plane
    sees it at grazing angles (cos theta -> 0) as ``height`` falls to just above its radius."""
    r = 0.1
    return Scene(_plane_camera(w, h), (_plane(), _sphere_light(r, (0.0, 1.9, height))))


def _closed(rho, w, h):
    cam = Camera(origin=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov=60.0, width=w, height=h)
    return Scene(cam, (Object(Sphere((0, 0, 0), 1.0, inward=True), Lambertian((rho,) * 3), AreaEmitter(CLOSED_LE)),))


def _sphere_plane(w, h):
    light = Object(Sphere(SPHERE_LIGHT["center"], SPHERE_LIGHT["radius"]), Black(), AreaEmitter(SPHERE_LIGHT["radiance"]))
    return Scene(_plane_camera(w, h), (_plane(), light))


def _translated(d, w, h):
    return transform(_sphere_plane(w, h), 1.0, tuple(np.full(3, d / math.sqrt(3.0))))


def _scaled(s, w, h):
    return transform(_sphere_plane(w, h), s)


def _ggx(alpha, w, h):
    return _furnace(RoughConductor(alpha))(w, h)


def _phong(exponent, w, h):
    return _furnace(Phong((1.0, 1.0, 1.0), exponent))(w, h)


def _dielectric(ior, w, h):
    return _furnace(Dielectric(ior))(w, h)


def _ends_lights(k, w, h):
    """Every light kind over the plane, of different powers (a three-entry pick table): a
    rectangle and a disk in z = 1.5 facing down, a small sphere at x = 1.5, z = 0.5. The
    coplanar lights cannot shadow one another, and no segment from the plane to them passes
    the sphere (at z <= 0.6 such a segment has x <= 1.12 < 1.4), so the irradiances add.

    The radiances are chosen so that the tracer's power pick table (pi A Le Y, normalised, its
    running sum in a fixed order of IEEE operations: the same on every machine) ends at
    1 - 2^-53, not 1: a uniform of 1 - 2^-53 then lies past the table, the case the family is for
    (``tests/furnace/test_stress_edges.py`` checks it). With the disk at Le = 8 it ended at exactly 1."""
    rect = Object(Rectangle((-1.5, -0.3, 1.5), (0.0, 0.6, 0.0), (1.0, 0.0, 0.0)), Black(), AreaEmitter((2.0,) * 3))
    disk = Object(Disk((-0.6, 1.0, 1.5), (0.0, 0.0, -1.0), 0.3), Black(), AreaEmitter((7.5,) * 3))
    ball = Object(Sphere((1.5, 0.0, 0.5), 0.1), Black(), AreaEmitter((40.0,) * 3))
    return Scene(_plane_camera(w, h), (_plane(), rect, disk, ball))


ENDS_LOBES = ((Lambertian((1.0, 1.0, 1.0)), RoughConductor(0.3), Phong((1.0, 1.0, 1.0), 20.0)), (0.4, 0.3, 0.3))


def _ends_lobes(k, w, h):
    """A sphere of 0.4 Lambertian + 0.3 GGX (alpha 0.3) + 0.3 Phong (n 20) in a uniform
    environment (weights whose running sum 0.4 + 0.3 + 0.3 is 1 only to rounding)."""
    from .model import Mixture
    return _furnace(Mixture(*ENDS_LOBES))(w, h)


_ENDS_WHY = ("u = 0 and u = 1 - 2^-53 (float32: 1 - 2^-24) are legal outputs of a uniform generator that a run "
             "of millions of samples almost never draws: here one in 16 of the tracer's uniforms is forced there. "
             "They put directions on the horizon (cos = 0, pdf = 0: 0 / 0), points on a light's rim, and u = 1 - "
             "2^-53 past the last entry of a pick table whose running sum rounds below 1; the expectation is no "
             "longer the closed form, so the checks are: every sample finite, none negative, none absurdly large")


def _forced(k):
    return {"force_u": int(k)}


def _ends_family(name, scene_what, build, radiance, estimators, tags):
    """A forced-ends family: k = 0, 24, 53 of ``EstimatorConfig.force_u`` on one scene."""
    return Family(name, f"k of the forced uniform 1 - 2^-k (k = 0: u = 0), {scene_what}", (0, 24, 53), _ENDS_WHY,
                  build, radiance, estimators, "finite, non-negative, bounded samples (the mean is not tested)",
                  tags, axis=lambda k: 2.0 ** -k if k else 1.0, axis_name="1 - u", options=_forced)


_LIGHTS = ("brdf", "light", "mis-power", "mis-power-solid-angle")
FAMILIES = {f.name: f for f in (
    Family("sphere-light-shrink", "sphere light radius (constant power)", (1e-1, 1e-2, 1e-3, 1e-4, 1e-5),
           "a light of fixed power shrinking to a point: BSDF sampling finds it ever more rarely (variance ~ "
           "r^-2), area sampling of a sphere wastes the far half, and the pdf of a light sample (~ 1 / r^2) "
           "and its radiance (~ 1 / r^2) grow towards float32's range",
           _shrinking_sphere, _plane_lights_radiance, _LIGHTS,
           "BSDF sampling: variance ~ r^-2; light sampling: bounded", ("sphere-light",)),
    Family("disk-light-shrink", "disk light radius (constant power)", (1e-1, 1e-2, 1e-3, 1e-4, 1e-5),
           "a disk light shrinking at constant power: as the sphere, and a one-sided emitter whose area pdf "
           "1 / (pi r^2) overflows float32 at r ~ 1e-19 and loses digits far sooner",
           _shrinking_disk, _plane_lights_radiance, ("brdf", "light", "mis-power"),
           "BSDF sampling: variance ~ r^-2; light sampling: bounded", ("disk-light",)),
    Family("rect-light-shrink", "side of a square light (constant power)", (1e-1, 1e-2, 1e-3, 1e-4, 1e-5),
           "a rectangle light shrinking at constant power: its area pdf 1 / side^2 and radiance ~ side^-2 grow "
           "together, Lambert's polygon formula and the light's own normal (edge0 x edge1 ~ side^2) lose "
           "digits, and BSDF sampling finds it ever more rarely",
           _shrinking_rect, _plane_lights_radiance, ("brdf", "light", "mis-power"),
           "BSDF sampling: variance ~ side^-2; light sampling: bounded", ("rect-light",)),
    Family("light-touching", "gap between a small sphere light and the plane", (1e-1, 1e-2, 1e-3, 1e-4),
           "a light almost touching the surface: shadow rays of length ~ gap, where a ray offset of fixed size "
           "skips the light or hits the surface again; 1 / d^2 in the light pdf near the contact point",
           _touching, _plane_lights_radiance, ("light", "mis-power", "mis-power-solid-angle"),
           "light sampling: bounded away from the contact; the pixel under the light grows like 1 / gap", ()),
    Family("light-to-horizon", "height of a sphere light of radius 0.1 at the plane's far edge", (1.0, 0.3, 0.15, 0.11),
           "a light sliding down to the horizon: cos theta -> 0 at the shading points, grazing shadow rays along "
           "the surface, cosine sampling that almost never goes there",
           _horizon, _plane_lights_radiance, ("brdf", "light", "mis-power"), "", ()),
    Family("closed-furnace-albedo", "albedo of the emitting sphere around the camera", (0.99, 0.999, 0.9999),
           "albedo near one: 1 / (1 - rho) bounces on average (10 000 at 0.9999), where Russian roulette decides "
           "the variance (finite only for q >= rho^2-ish rules), hard depth caps bias the answer, and float32 "
           "throughput sums lose digits",
           _closed, _closed_radiance, ("brdf-rr-albedo", "light-rr-albedo"),
           "rr-albedo: relative variance ~ rho (bounded: Var = Le^2 rho / (1 - rho)^2 against L^2 = "
           "Le^2 / (1 - rho)^2); the work per path grows as 1 / (1 - rho)", ("closed",), size=1,
           axis=lambda rho: 1.0 - rho, axis_name="1 - rho"),
    Family("translated", "distance of the whole sphere-light-plane scene from the origin", (0.0, 1e3, 1e5, 1e7),
           "far from the origin a float32 coordinate keeps ~7 digits: at 1e7 its step is 1, larger than the "
           "scene; ray offsets that do not scale with the coordinates self-intersect or leak",
           _translated, _plane_lights_radiance, ("brdf", "light", "mis-power"),
           "unchanged by the move (same image)", ()),
    Family("scaled", "scale of the whole sphere-light-plane scene about the origin", (1e-4, 1.0, 1e4),
           "scaled by 1e-4 or 1e4: a fixed ray epsilon is larger than the scene or below its rounding, so "
           "shadow rays self-intersect or miss; the image must not change",
           _scaled, _plane_lights_radiance, ("brdf", "light", "mis-power"),
           "unchanged by the scale (same image)", ()),
    Family("ggx-alpha", "GGX roughness alpha of a conductor sphere (F = 1) in a uniform environment",
           (1e-2, 1e-3, 1e-4),
           "a near-delta microfacet lobe: D peaks at 1 / (pi alpha^2) (3e7 at 1e-4) over a cone of width "
           "~alpha, so visible-normal sampling must stay accurate at m ~ n, environment sampling almost "
           "never lands in the lobe, and alpha^2 ~ 1e-8 meets float32's 1e-7 epsilon in 1 + t^2 / alpha^2",
           _ggx, _lobe_furnace_radiance, ("brdf", "mis-power"),
           "BSDF sampling: bounded; environment sampling alone (--renderer reference:light): variance ~ alpha^-2, "
           "beyond what a t test on 512 spp can judge", ("glossy",),
           axis_name="alpha"),
    Family("phong-exponent", "normalised Phong exponent of a sphere in a uniform environment", (1e3, 1e4, 1e5),
           "a near-delta Phong lobe: cos^n with n up to 1e5 has width ~1 / sqrt(n), u^(1 / (n + 1)) sits "
           "within 1e-5 of 1 where float32 has 6e-8 steps, and environment sampling finds the lobe with "
           "probability ~ 1 / n",
           _phong, _lobe_furnace_radiance, ("brdf", "mis-power"),
           "BSDF sampling: bounded; environment sampling alone (--renderer reference:light): variance ~ n, "
           "beyond what a t test on 512 spp can judge", ("glossy",), axis_name="n"),
    Family("dielectric-ior", "relative index of a smooth dielectric sphere in a uniform environment",
           (1.5, 1.001, 0.999, 0.67, 0.5),
           "below 1 rays meeting the sphere beyond the critical angle are totally reflected (at 0.5 from "
           "30 degrees), refracted rays near it leave tangent to the surface (cos_t -> 0) and start on it "
           "again at once; near 1 the interface almost vanishes (F ~ 1e-7); every sample is exactly Le, "
           "so any error is the renderer's",
           _dielectric, _lossless_radiance, ("brdf", "mis-power"),
           "zero variance: every path's weight is exactly 1", ("delta", "dielectric"), axis_name="ior"),
    _ends_family("random-ends-lights", "lights of every kind", _ends_lights, _plane_lights_radiance,
                 ("brdf", "light", "mis-power", "mis-power-solid-angle", "uniform"), ("multi-light",)),
    _ends_family("random-ends-lobes", "a mixture of lobes", _ends_lobes, _mixture_furnace_radiance,
                 ("brdf", "light", "mis-power", "mis-balance", "uniform"), ("mixture",)),
)}


def family_names() -> list:
    return list(FAMILIES)


def member(name: str) -> AnalyticScene:
    """``stress:FAMILY@VALUE`` as a scene with its closed form."""
    body = name.removeprefix("stress:")
    fam, _, val = body.partition("@")
    f = FAMILIES.get(fam)
    if f is None or not val:
        raise UnknownSceneError(f"unknown stress scene {name!r}; families: {', '.join(FAMILIES)}")
    try:
        v = float(val)
    except ValueError:
        raise UnknownSceneError(f"stress scene {name!r}: {val!r} is not a number") from None
    return f.entry(v)
