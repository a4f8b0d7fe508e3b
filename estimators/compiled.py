"""A scene compiled once into flat arrays plus feature flags.

The flags let the path loop skip what a scene does not need: environment
lookups without an environment, emission checks without area lights, selection
with a single light, and shadow rays where visibility is certain (every
object is one closed convex surface seen from inside). Materials are
flattened per object, so the path loop only ever runs the kernels of the
materials it hits. ``specialise=False`` turns every flag to its general value,
which is how the specialisation benchmark measures the gain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from analytic_scenes.model import Scene, Sphere, Rectangle, Disk
from . import sampling as S
from .materials import flatten


@dataclass(frozen=True)
class Light:
    """One light of a compiled scene.

    ``obj`` is the object index of an area light (-1 otherwise), ``shape`` its
    index in the arrays of its kind (``sph_*``, ``rect_*``, ``disk_*``);
    ``area`` its surface area (area lights), ``position`` a point light's
    position; ``power_factor`` the emitted power per unit radiance (or
    intensity)."""

    kind: str            # environment | sphere | rectangle | disk | point
    radiance: np.ndarray  # radiance (area, env) or intensity (point), RGB
    obj: int = -1
    power_factor: float = 0.0
    shape: int = -1
    area: float = 0.0
    position: np.ndarray | None = None


@dataclass
class Compiled:
    scene: Scene
    # shapes (struct of arrays per kind) and their object indices
    sph_c: np.ndarray
    sph_r: np.ndarray
    sph_in: np.ndarray
    sph_obj: np.ndarray
    rect_c: np.ndarray
    rect_e0: np.ndarray
    rect_e1: np.ndarray
    rect_n: np.ndarray
    rect_a0: np.ndarray
    rect_a1: np.ndarray
    rect_obj: np.ndarray
    disk_c: np.ndarray
    disk_n: np.ndarray
    disk_r: np.ndarray
    disk_obj: np.ndarray
    obj_material: list      # per object: tuple of Components
    obj_emit: np.ndarray    # (n_obj, 3) area radiance (0 if none)
    obj_light: np.ndarray   # light index of an emitting object, -1 otherwise
    lights: list
    env: np.ndarray | None
    scale: float                  # the largest coordinate's magnitude
    scene_radius: float           # half the diagonal of the bounding box of the shapes and the camera
    # feature flags
    has_env: bool
    has_area: bool
    visibility_certain: bool
    specialised: bool = True

    @property
    def n_lights(self) -> int:
        return len(self.lights)


def _luminance(rgb) -> float:
    """Y of an RGB triple, summed in a fixed order in Python floats: every machine gets the same
    last bit (``np.dot`` goes through BLAS, whose rounding depends on the CPU, and a light-pick
    table built from it summed to exactly 1 on one machine and below 1 on another)."""
    w = S.luminance_weights()
    return float(w[0]) * float(rgb[0]) + float(w[1]) * float(rgb[1]) + float(w[2]) * float(rgb[2])


def light_powers(C) -> list[float]:
    """Luminance of each light's emitted power (area lights: pi A Le; point:
    4 pi I; environment: pi Le times the scene's bounding disk, pbrt's convention)."""
    out = []
    for lt in C.lights:
        out.append(lt.power_factor * _luminance(lt.radiance))
    return out


def light_selection(C: Compiled, light_pick: str) -> tuple[np.ndarray, bool]:
    """(pick probability of each light, whether a light is picked per shadow ray).
    ``all`` sends a shadow ray to every light (probability 1 each); with one
    light there is nothing to pick, unless specialisation is off."""
    n = C.n_lights
    if light_pick == "all" or n <= 1:
        pmf = np.ones(max(n, 1))
    elif light_pick == "uniform":
        pmf = np.full(n, 1.0 / n)
    else:
        pmf = S.light_pick_pmf(light_powers(C), "power")
    return pmf, light_pick != "all" and (n > 1 or not C.specialised)


def compile_scene(scene: Scene, *, specialise: bool = True) -> Compiled:
    objs = scene.objects
    pts = [np.asarray(scene.camera.origin)]
    sph, rect, disk = [], [], []
    for i, o in enumerate(objs):
        s = o.shape
        if isinstance(s, Sphere):
            sph.append((i, s))
            pts += [np.asarray(s.center) + s.radius, np.asarray(s.center) - s.radius]
        elif isinstance(s, Rectangle):
            rect.append((i, s))
            pts += list(s.vertices())
        elif isinstance(s, Disk):
            disk.append((i, s))
            pts += [np.asarray(s.center) + s.radius, np.asarray(s.center) - s.radius]
    pts = np.array(pts)
    scale = float(np.max(np.abs(pts))) or 1.0         # the largest coordinate (for the rounding of positions)
    scene_radius = float(0.5 * np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0

    def arr(seq, f, shape):
        return np.array([f(s) for _, s in seq], dtype=float).reshape((len(seq),) + shape)

    rect_n = arr(rect, lambda s: s.normal, (3,))
    e0 = arr(rect, lambda s: s.edge0, (3,))
    e1 = arr(rect, lambda s: s.edge1, (3,))
    # dual basis: (p - c).a0 = s, (p - c).a1 = t for p = c + s e0 + t e1
    a0 = np.array([np.cross(b, n) / np.dot(a, np.cross(b, n)) for a, b, n in zip(e0, e1, rect_n)]).reshape(-1, 3)
    a1 = np.array([np.cross(n, a) / np.dot(b, np.cross(n, a)) for a, b, n in zip(e0, e1, rect_n)]).reshape(-1, 3)

    lights: list[Light] = []
    obj_light = np.full(len(objs), -1)
    obj_emit = np.zeros((len(objs), 3))
    index_in_kind = {i: k for seq in (sph, rect, disk) for k, (i, _) in enumerate(seq)}
    for i, o in enumerate(objs):
        if o.emitter is None:
            continue
        le = np.asarray(o.emitter.radiance, float)
        obj_emit[i] = le
        obj_light[i] = len(lights)
        lights.append(Light(o.shape.kind, le, i, math.pi * o.shape.area, shape=index_in_kind[i],
                            area=o.shape.area))
    env = None
    if scene.environment is not None:
        env = np.asarray(scene.environment.radiance, float)
        # pbrt's convention: the power an infinite light sends into the scene's bounding disk
        lights.append(Light("environment", env, -1, math.pi * math.pi * scene_radius**2))
    for p in scene.point_lights:
        inten = np.asarray(p.intensity, float)
        lights.append(Light("point", inten, -1, 4 * math.pi, position=np.asarray(p.position, float)))

    mats = [flatten(o.material) for o in objs]
    # every object is one inward sphere: any segment between points inside it is unoccluded
    enclosure = (len(objs) == 1 and isinstance(objs[0].shape, Sphere) and objs[0].shape.inward)
    if enclosure:
        s = objs[0].shape
        inside = lambda p: np.linalg.norm(np.asarray(p) - np.asarray(s.center)) < s.radius  # noqa: E731
        enclosure = inside(scene.camera.origin) and all(inside(p.position) for p in scene.point_lights)
    return Compiled(
        scene=scene,
        sph_c=arr(sph, lambda s: s.center, (3,)), sph_r=arr(sph, lambda s: s.radius, ()),
        sph_in=np.array([s.inward for _, s in sph], bool), sph_obj=np.array([i for i, _ in sph], int),
        rect_c=arr(rect, lambda s: s.corner, (3,)), rect_e0=e0, rect_e1=e1, rect_n=rect_n,
        rect_a0=a0, rect_a1=a1, rect_obj=np.array([i for i, _ in rect], int),
        disk_c=arr(disk, lambda s: s.center, (3,)), disk_n=arr(disk, lambda s: s.normal, (3,)),
        disk_r=arr(disk, lambda s: s.radius, ()), disk_obj=np.array([i for i, _ in disk], int),
        obj_material=mats, obj_emit=obj_emit, obj_light=obj_light, lights=lights, env=env, scale=scale, scene_radius=scene_radius,
        has_env=(env is not None) if specialise else True,
        has_area=bool(np.any(obj_light >= 0)) if specialise else True,
        visibility_certain=bool(enclosure) if specialise else False,
        specialised=specialise,
    )
