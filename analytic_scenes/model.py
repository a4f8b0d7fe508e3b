"""Scene model: frozen, validated dataclasses.

Every constructor validates its fields and raises :class:`SceneError` with a
message naming the field and the offending value. Vectors are stored as tuples
of floats so that scenes are hashable and serialise losslessly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Union

import numpy as np

__all__ = [
    "SceneError", "Camera", "Sphere", "Rectangle", "Disk", "Lambertian", "Phong",
    "Mirror", "Dielectric", "RoughConductor", "Mixture", "Black", "Environment",
    "AreaEmitter", "PointLight", "Object", "Scene", "Material", "Shape",
]


class SceneError(ValueError):
    """A scene description is malformed; the message names field and value."""


Vec3 = tuple[float, float, float]


def _vec3(owner: str, name: str, value) -> Vec3:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise SceneError(f"{owner}.{name} must be 3 numbers, got {str(value)[:60]!r}") from None
    if arr.shape != (3,):
        raise SceneError(f"{owner}.{name} must be 3 numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{owner}.{name} must be finite, got {value!r}")
    if np.any(np.abs(arr) > MAX_COORD):
        raise SceneError(f"{owner}.{name} must be within +-{MAX_COORD:g} (its square would overflow), got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


MAX_COORD = 1e150
"""Largest coordinate, vector component or radius: beyond it a dot product overflows float64."""
MAX_RADIANCE = 1e100
"""Largest radiance or intensity: beyond it the third moment of a sample (its cube) overflows."""


def _rgb(owner: str, name: str, value, *, lo=0.0, hi=MAX_RADIANCE) -> Vec3:
    if np.isscalar(value):
        value = (value, value, value)
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise SceneError(f"{owner}.{name} must be an RGB triple, got {str(value)[:60]!r}") from None
    if arr.shape != (3,):
        raise SceneError(f"{owner}.{name} must be an RGB triple, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{owner}.{name} must be finite, got {value!r}")
    if np.any(arr < lo) or np.any(arr > hi):
        rng = f"[{lo:g}, {hi:g}]" + (" (beyond, a sample's cube overflows)" if hi == MAX_RADIANCE else "")
        raise SceneError(f"{owner}.{name} must be {rng} per channel, got {tuple(arr.tolist())}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _positive(owner: str, name: str, value, *, hi: float = math.inf) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise SceneError(f"{owner}.{name} must be a number, got {str(value)[:40]!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise SceneError(f"{owner}.{name} must be > 0 and finite, got {value!r}")
    if v > hi:
        raise SceneError(f"{owner}.{name} must be at most {hi:g} (its square would overflow), got {value!r}")
    return v


def _cross3(a, b) -> np.ndarray:
    """a x b of two 3-vectors: np.cross's products and differences, in its order (the same bits),
    without its axis handling (25 us a call here against 2.6; every render of our tracer asks for
    its camera's frame)."""
    a0, a1, a2 = (float(x) for x in a)
    b0, b1, b2 = (float(x) for x in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _norm(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


# --------------------------------------------------------------------- camera
@dataclass(frozen=True)
class Camera:
    """Pinhole perspective camera.

    ``fov`` is the *vertical* field of view in degrees. Pixel ``(i, j)`` (row,
    column; row 0 at the top) with film offset ``(u, v)`` in [0,1)^2 looks along
    ``normalize(forward + x*right + y*up)`` with
    ``x = (2 (j+u)/W - 1) tan(fov/2) W/H`` and ``y = (1 - 2 (i+v)/H) tan(fov/2)``.
    Measurement ``center`` uses one ray at ``(u, v) = (0.5, 0.5)``; ``box``
    averages uniformly over the pixel footprint on the film (Mitsuba's box filter).
    """

    origin: Vec3 = (0.0, 0.0, 0.0)
    target: Vec3 = (0.0, 0.0, -1.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0
    width: int = 32
    height: int = 32

    def __post_init__(self):
        o = _vec3("Camera", "origin", self.origin)
        t = _vec3("Camera", "target", self.target)
        u = _vec3("Camera", "up", self.up)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "target", t)
        object.__setattr__(self, "up", u)
        fwd = np.subtract(t, o)
        if np.linalg.norm(fwd) == 0:
            raise SceneError(f"Camera.target must differ from Camera.origin, both {o}")
        if np.linalg.norm(np.cross(fwd, u)) < 1e-9 * np.linalg.norm(fwd) * max(np.linalg.norm(u), 1e-300):
            raise SceneError(f"Camera.up {u} must not be parallel to the view direction {tuple(fwd)}")
        try:
            fov = float(self.fov)
        except (TypeError, ValueError):
            raise SceneError(f"Camera.fov must be a number, got {self.fov!r}") from None
        if not (0.0 < fov < 180.0):
            raise SceneError(f"Camera.fov must be in (0, 180) degrees, got {self.fov!r}")
        object.__setattr__(self, "fov", fov)
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise SceneError(f"Camera.{name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))

    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Orthonormal (right, up, forward) of the camera."""
        fwd = _norm(np.subtract(self.target, self.origin))
        right = _norm(_cross3(fwd, self.up))
        up = _cross3(right, fwd)
        return right, up, fwd

    def with_resolution(self, width: int, height: int) -> "Camera":
        return Camera(self.origin, self.target, self.up, self.fov, width, height)

    def directions(self, rows, cols, u, v) -> np.ndarray:
        """Unit ray directions (N, 3) for pixel indices and film offsets."""
        right, up, fwd = self.frame()
        th = math.tan(math.radians(self.fov) / 2)
        x = (2.0 * (np.asarray(cols) + u) / self.width - 1.0) * th * self.width / self.height
        y = (1.0 - 2.0 * (np.asarray(rows) + v) / self.height) * th
        d = fwd[None, :] + x[:, None] * right[None, :] + y[:, None] * up[None, :]
        return d / np.linalg.norm(d, axis=1, keepdims=True)


# --------------------------------------------------------------------- shapes
@dataclass(frozen=True)
class Sphere:
    """Sphere; ``inward=True`` makes its surface normal (and emission) face the centre."""

    center: Vec3 = (0.0, 0.0, 0.0)
    radius: float = 1.0
    inward: bool = False
    kind: Literal["sphere"] = field(default="sphere", init=False)

    def __post_init__(self):
        object.__setattr__(self, "center", _vec3("Sphere", "center", self.center))
        object.__setattr__(self, "radius", _positive("Sphere", "radius", self.radius, hi=MAX_COORD))
        if not isinstance(self.inward, (bool, np.bool_)):
            raise SceneError(f"Sphere.inward must be a bool, got {self.inward!r}")
        object.__setattr__(self, "inward", bool(self.inward))

    @property
    def area(self) -> float:
        return 4.0 * math.pi * self.radius**2


@dataclass(frozen=True)
class Rectangle:
    """Parallelogram ``corner + s*edge0 + t*edge1``, s,t in [0,1].

    The surface normal is ``normalize(edge0 x edge1)``; an area emitter on it
    emits on that side only.
    """

    corner: Vec3 = (-1.0, -1.0, 0.0)
    edge0: Vec3 = (2.0, 0.0, 0.0)
    edge1: Vec3 = (0.0, 2.0, 0.0)
    kind: Literal["rectangle"] = field(default="rectangle", init=False)

    def __post_init__(self):
        c = _vec3("Rectangle", "corner", self.corner)
        e0 = _vec3("Rectangle", "edge0", self.edge0)
        e1 = _vec3("Rectangle", "edge1", self.edge1)
        n = np.cross(e0, e1)
        scale = np.linalg.norm(e0) * np.linalg.norm(e1)
        if scale == 0 or np.linalg.norm(n) <= 1e-9 * scale:
            raise SceneError(f"Rectangle is degenerate: edge0={e0} and edge1={e1} span no area")
        object.__setattr__(self, "corner", c)
        object.__setattr__(self, "edge0", e0)
        object.__setattr__(self, "edge1", e1)

    @property
    def normal(self) -> np.ndarray:
        return _norm(np.cross(self.edge0, self.edge1))

    @property
    def area(self) -> float:
        # (in Python floats, in a fixed order: np.linalg.norm goes through BLAS, whose last bit
        # depends on the CPU)
        (a, b, c), (d, e, f) = (tuple(map(float, v)) for v in (self.edge0, self.edge1))
        x, y, z = b * f - c * e, c * d - a * f, a * e - b * d
        return math.sqrt(x * x + y * y + z * z)

    def vertices(self) -> np.ndarray:
        c, e0, e1 = (np.asarray(a) for a in (self.corner, self.edge0, self.edge1))
        return np.array([c, c + e0, c + e0 + e1, c + e1])


@dataclass(frozen=True)
class Disk:
    """Disk of ``radius`` around ``center``, one-sided normal ``normal``."""

    center: Vec3 = (0.0, 0.0, 0.0)
    normal: Vec3 = (0.0, 0.0, 1.0)
    radius: float = 1.0
    kind: Literal["disk"] = field(default="disk", init=False)

    def __post_init__(self):
        object.__setattr__(self, "center", _vec3("Disk", "center", self.center))
        n = np.asarray(_vec3("Disk", "normal", self.normal))
        if np.linalg.norm(n) == 0:
            raise SceneError(f"Disk.normal must be non-zero, got {self.normal!r}")
        object.__setattr__(self, "normal", tuple(float(x) for x in n / np.linalg.norm(n)))
        object.__setattr__(self, "radius", _positive("Disk", "radius", self.radius, hi=MAX_COORD))

    @property
    def area(self) -> float:
        return math.pi * self.radius**2


Shape = Union[Sphere, Rectangle, Disk]


# ------------------------------------------------------------------ materials
@dataclass(frozen=True)
class Lambertian:
    """fr = albedo / pi."""

    albedo: Vec3 = (0.5, 0.5, 0.5)
    kind: Literal["lambertian"] = field(default="lambertian", init=False)

    def __post_init__(self):
        object.__setattr__(self, "albedo", _rgb("Lambertian", "albedo", self.albedo, hi=1.0))


@dataclass(frozen=True)
class Black:
    """Absorbs everything (the surface of a pure emitter)."""

    kind: Literal["black"] = field(default="black", init=False)


@dataclass(frozen=True)
class Phong:
    """Normalised modified Phong lobe: fr = ks (n+2)/(2 pi) max(0, cos a)^n,
    a the angle between wi and the mirror direction of wo. Energy conserving for
    ks <= 1 (albedo = ks at normal incidence, less at grazing)."""

    ks: Vec3 = (1.0, 1.0, 1.0)
    exponent: float = 20.0
    kind: Literal["phong"] = field(default="phong", init=False)

    def __post_init__(self):
        object.__setattr__(self, "ks", _rgb("Phong", "ks", self.ks, hi=1.0))
        e = float(self.exponent) if isinstance(self.exponent, (int, float, np.number)) else None
        if e is None or not math.isfinite(e) or e < 0:
            raise SceneError(f"Phong.exponent must be a finite number >= 0, got {self.exponent!r}")
        object.__setattr__(self, "exponent", e)


@dataclass(frozen=True)
class Mirror:
    """Perfect specular reflection with RGB reflectance."""

    reflectance: Vec3 = (1.0, 1.0, 1.0)
    kind: Literal["mirror"] = field(default="mirror", init=False)

    def __post_init__(self):
        object.__setattr__(self, "reflectance", _rgb("Mirror", "reflectance", self.reflectance, hi=1.0))


@dataclass(frozen=True)
class Dielectric:
    """Smooth dielectric interface with unpolarised Fresnel; ``ior`` is
    interior over exterior index."""

    ior: float = 1.5
    kind: Literal["dielectric"] = field(default="dielectric", init=False)

    def __post_init__(self):
        object.__setattr__(self, "ior", _positive("Dielectric", "ior", self.ior))


SHADOWINGS = ("separable", "correlated", "schlick")
"""The shadowing-masking terms of a rough conductor (:class:`RoughConductor`)."""


@dataclass(frozen=True)
class RoughConductor:
    """GGX microfacet reflection with Fresnel = 1 and a shadowing-masking term, one of
    ``separable`` Smith G1(wo) G1(wi) (Mitsuba's ``roughconductor`` with ``material="none"``),
    ``correlated``, the height-correlated Smith 1 / (1 + Lambda(wo) + Lambda(wi)) (Cycles 4 and
    later, Glossy BSDF "GGX"), or ``schlick``, Schlick's separable approximation
    G1(mu) = mu / (mu (1 - alpha^2) + alpha^2) (LuxCore's ``metal2``, whose "Schlick distribution"
    D is GGX's with alpha^2 = u v, its two roughnesses). They differ away from normal incidence,
    so a scene says which it means."""

    alpha: float = 0.3
    reflectance: Vec3 = (1.0, 1.0, 1.0)
    shadowing: Literal["separable", "correlated", "schlick"] = "separable"
    kind: Literal["roughconductor"] = field(default="roughconductor", init=False)

    def __post_init__(self):
        a = _positive("RoughConductor", "alpha", self.alpha)
        if a > 4.0:
            raise SceneError(f"RoughConductor.alpha must be in (0, 4], got {self.alpha!r}")
        if self.shadowing not in SHADOWINGS:
            raise SceneError(f"RoughConductor.shadowing must be one of {', '.join(SHADOWINGS)}, got {self.shadowing!r}")
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "reflectance", _rgb("RoughConductor", "reflectance", self.reflectance, hi=1.0))


@dataclass(frozen=True)
class Mixture:
    """Picks component i with probability ``weights[i]``; the remainder
    1 - sum(weights) is absorbed. fr = sum_i weights[i] fr_i."""

    components: tuple = ()
    weights: tuple = ()
    kind: Literal["mixture"] = field(default="mixture", init=False)

    def __post_init__(self):
        comps = tuple(self.components)
        w = tuple(float(x) for x in self.weights)
        if len(comps) == 0:
            raise SceneError("Mixture.components must not be empty")
        if len(comps) != len(w):
            raise SceneError(f"Mixture.weights has {len(w)} entries for {len(comps)} components")
        for c in comps:
            if isinstance(c, (Mixture, Black)) or not hasattr(c, "kind"):
                raise SceneError(f"Mixture.components must be non-mixture materials, got {c!r}")
        if any((not math.isfinite(x)) or x < 0 for x in w):
            raise SceneError(f"Mixture.weights must be >= 0 and finite, got {w}")
        if sum(w) > 1.0 + 1e-12:
            raise SceneError(f"Mixture.weights must sum to <= 1, got {w} (sum {sum(w):.6g})")
        object.__setattr__(self, "components", comps)
        object.__setattr__(self, "weights", w)


Material = Union[Lambertian, Black, Phong, Mirror, Dielectric, RoughConductor, Mixture]
DELTA_KINDS = frozenset({"mirror", "dielectric"})


# ------------------------------------------------------------------ emitters
@dataclass(frozen=True)
class Environment:
    """Constant environment of radiance ``radiance`` from every direction."""

    radiance: Vec3 = (1.0, 1.0, 1.0)
    kind: Literal["environment"] = field(default="environment", init=False)

    def __post_init__(self):
        object.__setattr__(self, "radiance", _rgb("Environment", "radiance", self.radiance))


@dataclass(frozen=True)
class AreaEmitter:
    """Diffuse emission of constant radiance from the front side of a shape."""

    radiance: Vec3 = (1.0, 1.0, 1.0)
    kind: Literal["area"] = field(default="area", init=False)

    def __post_init__(self):
        object.__setattr__(self, "radiance", _rgb("AreaEmitter", "radiance", self.radiance))


@dataclass(frozen=True)
class PointLight:
    """Isotropic point light of radiant intensity ``intensity`` (W/sr per channel)."""

    position: Vec3 = (0.0, 0.0, 0.0)
    intensity: Vec3 = (1.0, 1.0, 1.0)
    kind: Literal["point"] = field(default="point", init=False)

    def __post_init__(self):
        object.__setattr__(self, "position", _vec3("PointLight", "position", self.position))
        object.__setattr__(self, "intensity", _rgb("PointLight", "intensity", self.intensity))


@dataclass(frozen=True)
class Object:
    """A shape with a material and optionally an area emitter."""

    shape: Shape
    material: Material = Black()
    emitter: AreaEmitter | None = None

    def __post_init__(self):
        if not isinstance(self.shape, (Sphere, Rectangle, Disk)):
            raise SceneError(f"Object.shape must be a Sphere, Rectangle or Disk, got {self.shape!r}")
        if not hasattr(self.material, "kind") or isinstance(self.material, (Environment, AreaEmitter, PointLight)):
            raise SceneError(f"Object.material must be a material, got {self.material!r}")
        if self.emitter is not None and not isinstance(self.emitter, AreaEmitter):
            raise SceneError(f"Object.emitter must be an AreaEmitter or None, got {self.emitter!r}")


ABSURD_FACTOR = 1e12
"""See :attr:`Scene.absurd_sample`."""


@dataclass(frozen=True)
class Scene:
    """A camera, objects, an optional environment and point lights."""

    camera: Camera
    objects: tuple = ()
    environment: Environment | None = None
    point_lights: tuple = ()

    def __post_init__(self):
        if not isinstance(self.camera, Camera):
            raise SceneError(f"Scene.camera must be a Camera, got {self.camera!r}")
        objs = tuple(self.objects)
        for o in objs:
            if not isinstance(o, Object):
                raise SceneError(f"Scene.objects must hold Object instances, got {o!r}")
        pls = tuple(self.point_lights)
        for p in pls:
            if not isinstance(p, PointLight):
                raise SceneError(f"Scene.point_lights must hold PointLight instances, got {p!r}")
        if self.environment is not None and not isinstance(self.environment, Environment):
            raise SceneError(f"Scene.environment must be an Environment or None, got {self.environment!r}")
        object.__setattr__(self, "objects", objs)
        object.__setattr__(self, "point_lights", pls)

    @property
    def largest_emission(self) -> float:
        """The largest radiance an emitter (area or environment) has, or intensity a point light
        has, in any channel (0 for a scene without lights)."""
        le = [max(o.emitter.radiance) for o in self.objects if o.emitter is not None]
        le += [max(self.environment.radiance)] if self.environment is not None else []
        le += [max(p.intensity) for p in self.point_lights]
        return max([0.0] + le)

    @property
    def absurd_sample(self) -> float:
        """A sample above this is "absurdly large": ABSURD_FACTOR x the largest emission (at least
        1). No estimator comes near it on a correct path (BSDF sampling of the stress families'
        smallest light reaches ~1e-9 of it), while a pdf underflowing towards 0, or a weight
        divided by a cosine of 1e-30, lands far above."""
        return ABSURD_FACTOR * max(1.0, self.largest_emission)

    def with_resolution(self, width: int, height: int) -> "Scene":
        return Scene(self.camera.with_resolution(width, height), self.objects,
                     self.environment, self.point_lights)
