"""The catalogue of named scenes with closed-form answers.

Each entry documents its derivation next to its numbers. An entry builds a
:class:`~analytic_scenes.model.Scene` at any resolution, shades camera rays in
closed form (for :func:`~analytic_scenes.reference.pixel_reference`), and,
where theory gives it, the per-sample variance of named estimators.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import closed_forms as cf
from .model import (AreaEmitter, Black, Camera, Dielectric, Disk, Environment, Lambertian,
                    Mirror, Mixture, Object, Phong, PointLight, Rectangle, RoughConductor,
                    Scene, Sphere)
from .reference import Reference, first_hit, pixel_reference

__all__ = ["AnalyticScene", "CATALOGUE", "get", "names", "UnknownSceneError"]


REFERENCES_KEPT = 8
"""How many (scene, measurement) references each catalogue entry keeps (:meth:`AnalyticScene.reference`)."""


class UnknownSceneError(KeyError):
    def __str__(self):
        return self.args[0]


@dataclass(frozen=True)
class AnalyticScene:
    """A scene with a closed-form answer.

    ``radiance`` maps (scene, hit points, normals, wo, object index) of the
    primary hit to radiance; ``variances`` maps an estimator variant name to a
    function (scene, measurement) -> per-sample variance image, valid on the
    reference mask (the mean is constant on every region of these scenes, so
    the box footprint adds no variance there).
    """

    name: str
    summary: str
    derivation: str
    build: Callable[[int, int], Scene]
    radiance: Callable
    default_size: tuple[int, int] = (32, 32)
    variances: dict = field(default_factory=dict)
    truncated: Callable | None = None  # (scene, max_depth) -> reference value (H,W,3) for no-RR variants
    tags: tuple = ()
    closed_form = True                 # (a class constant: the SceneEntry protocol's; a UserScene has none)
    _references: dict = field(default_factory=dict, init=False, compare=False, repr=False)  # (not carried by replace)

    def scene(self, width: int | None = None, height: int | None = None) -> Scene:
        w, h = self.default_size
        return self.build(width or w, height or h)

    def shade(self, scene: Scene):
        def _shade(o, d):
            t, idx = first_hit(scene, o, d)
            out = np.zeros((len(o), 3))
            env = scene.environment.radiance if scene.environment is not None else (0.0, 0.0, 0.0)
            miss = idx < 0
            out[miss] = env
            for k, obj in enumerate(scene.objects):
                sel = idx == k
                if not np.any(sel):
                    continue
                p = o[sel] + t[sel, None] * d[sel]
                n = _normal(obj.shape, p)
                wo = -d[sel]
                out[sel] = self.radiance(scene, p, n, wo, k)
            return out, idx
        return _shade

    def reference(self, scene: Scene | None = None, measurement: str = "box") -> Reference:
        """The closed-form pixel measurement of ``scene`` (:func:`pixel_reference`). Kept for the
        last REFERENCES_KEPT (scene, measurement) pairs, with read-only arrays: a suite asks for
        the same scene's reference once per estimator (the quick suite 37 times for 16 scene and
        measurement pairs, ~0.2 s each in its main process), and the scene, a frozen value, is the key."""
        scene = scene or self.scene()
        try:
            key = (scene, measurement)
            hit = self._references.get(key)
        except TypeError:                 # (an unhashable measurement: computed each time)
            return pixel_reference(scene.camera, self.shade(scene), measurement)
        if hit is None:
            hit = pixel_reference(scene.camera, self.shade(scene), measurement)
            for a in (hit.value, hit.mask, hit.variance):
                if a is not None:
                    a.setflags(write=False)
            while len(self._references) >= REFERENCES_KEPT:
                self._references.pop(next(iter(self._references)))
            self._references[key] = hit
        return hit

    def emission_reference(self, scene: Scene | None = None, measurement: str = "box") -> Reference:
        """Paths of one vertex (``max_depth = 1``): what the camera sees with no scattering, the
        environment where it misses and an emitter's radiance on its front side, else 0."""
        scene = scene or self.scene()

        def _shade(o, d):
            t, idx = first_hit(scene, o, d)
            out = np.zeros((len(o), 3))
            out[idx < 0] = scene.environment.radiance if scene.environment is not None else (0.0, 0.0, 0.0)
            for k, obj in enumerate(scene.objects):
                sel = idx == k
                if np.any(sel):
                    p = o[sel] + t[sel, None] * d[sel]
                    out[sel] = _emitted(obj, _normal(obj.shape, p), -d[sel])
            return out, idx
        return pixel_reference(scene.camera, _shade, measurement)

    def variance(self, variant: str, scene: Scene | None = None, measurement: str = "box"):
        """Per-sample variance image of ``variant`` or None if theory gives none."""
        f = self.variances.get(variant)
        if f is None:
            return None
        scene = scene or self.scene()
        return f(scene, measurement)


def _normal(shape, p):
    if isinstance(shape, Sphere):
        n = (p - np.asarray(shape.center)) / shape.radius
        return -n if shape.inward else n
    if isinstance(shape, Rectangle):
        return np.broadcast_to(shape.normal, p.shape)
    return np.broadcast_to(np.asarray(shape.normal), p.shape)


def _emitted(obj, n, wo):
    """Radiance leaving the front side of an area emitter towards wo."""
    if obj.emitter is None:
        return np.zeros((len(n), 3))
    front = np.einsum("ij,ij->i", n, wo) > 0
    return front[:, None] * np.asarray(obj.emitter.radiance)[None, :]


def _const_image(scene: Scene, region_values: Callable):
    """Variance image by region: region_values(index) -> RGB for each object
    index (-1 background), evaluated on pixel-centre rays (constant per region)."""
    cam = scene.camera
    rows, cols = np.divmod(np.arange(cam.height * cam.width), cam.width)
    d = cam.directions(rows, cols, 0.5, 0.5)
    o = np.broadcast_to(np.asarray(cam.origin), d.shape)
    _, idx = first_hit(scene, o, d)
    out = np.zeros((len(d), 3))
    for k in np.unique(idx):
        out[idx == k] = region_values(int(k))
    return out.reshape(cam.height, cam.width, 3)


_REG: dict[str, AnalyticScene] = {}


def _register(entry: AnalyticScene) -> AnalyticScene:
    _REG[entry.name] = entry
    return entry


def names() -> list[str]:
    return list(_REG)


def get(name: str) -> AnalyticScene:
    """A catalogue scene by name (``analytic_scenes.get`` also finds stress members)."""
    try:
        return _REG[name]
    except KeyError:
        close = difflib.get_close_matches(name, names(), n=3, cutoff=0.4)
        hint = f"; did you mean {', '.join(close)}?" if close else f"; known: {', '.join(names())}"
        raise UnknownSceneError(f"unknown scene {name!r}{hint}") from None


CATALOGUE = _REG

# =================================================================== furnaces
OPEN_ALBEDO = (0.25, 0.5, 0.75)
ENV_LE = (1.0, 1.0, 1.0)


def _orbit_camera(w, h, dist=3.5, fov=45.0):
    return Camera(origin=(0.0, 0.0, dist), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=fov, width=w, height=h)


def _furnace(material):
    def build(w, h):
        return Scene(_orbit_camera(w, h), (Object(Sphere((0, 0, 0), 1.0), material),), Environment(ENV_LE))
    return build


def _open_furnace_radiance(scene, p, n, wo, k):
    return np.broadcast_to(np.multiply(OPEN_ALBEDO, scene.environment.radiance), (len(p), 3))


def _gl_moment(f, n=64):
    """int_0^1 f(mu) d mu by Gauss-Legendre (f smooth and bounded on [0,1])."""
    x, w = cf.gauss_legendre(n, 0.0, 1.0)
    return float(np.sum(w * f(x)))


def _open_var(second_moment_over_mean2: Callable[[np.ndarray], np.ndarray]):
    """Variance factory for the open furnace: on the sphere a sample is
    rho*Le*g where g has E[g] = 1 and E[g^2] = m2 (per channel, may depend on
    rho); the background is exact (zero variance)."""
    def f(scene, measurement):
        rho = np.asarray(OPEN_ALBEDO)
        le = np.asarray(scene.environment.radiance)
        m2 = np.asarray(second_moment_over_mean2(rho), dtype=float)
        sph = (rho * le) ** 2 * (m2 - 1.0)
        return _const_image(scene, lambda k: sph if k == 0 else np.zeros(3))
    return f


def _mis_m2(heuristic: str):
    """E[X^2]/(rho Le)^2 for one cosine-BSDF sample plus one uniform-sphere
    environment sample combined by MIS, on a convex Lambertian surface.

    With mu = cos(theta): p_b = mu/pi, p_l = 1/(4 pi). Balance weights give
    both techniques the same contribution g(mu) = 4 mu / (1 + 4 mu) (times
    rho Le); the power heuristic gives g_b = 16 mu^2/(1 + 16 mu^2) * 1/mu ...
    written out below. The light sample has mu uniform on [-1, 1] (zero below
    the horizon), the BSDF sample density 2 mu on [0, 1]. The two samples are
    independent, so Var = Var(A) + Var(B).
    """
    if heuristic == "balance":
        ga = gb = lambda mu: 4 * mu / (1 + 4 * mu)  # noqa: E731
    else:
        ga = lambda mu: 4 * mu / (1 + 16 * mu * mu)  # noqa: E731  w_l*4mu, w_l = 1/(1+16mu^2)
        gb = lambda mu: 16 * mu * mu / (1 + 16 * mu * mu)  # noqa: E731
    ea = 0.5 * _gl_moment(ga)
    eb = _gl_moment(lambda m: gb(m) * 2 * m)
    ea2 = 0.5 * _gl_moment(lambda m: ga(m) ** 2)
    eb2 = _gl_moment(lambda m: gb(m) ** 2 * 2 * m)
    mean = ea + eb
    var = (ea2 - ea**2) + (eb2 - eb**2)
    return lambda rho: np.full(3, (var + mean**2) / mean**2)


_register(AnalyticScene(
    name="open-furnace-diffuse",
    summary="diffuse sphere, albedo per channel, in a constant environment",
    derivation="""A convex Lambertian sphere in a uniform environment Le: every
    direction leaving the sphere escapes (convexity), so one bounce is exact:
    L = int (rho/pi) Le cos d omega = rho Le on the sphere, Le elsewhere.
    Per-sample variances (mu = cos theta of the sampled direction):
    uniform hemisphere: X = 2 rho Le mu, mu ~ U(0,1) -> Var = (rho Le)^2 / 3;
    cosine: X = rho Le exactly -> 0; uniform-sphere environment sampling:
    X = 4 rho Le mu [mu > 0], mu ~ U(-1,1) -> Var = 5/3 (rho Le)^2;
    Russian roulette with survival q after sampling divides by q:
    E[X^2] gains a factor 1/q (q = max albedo for the albedo rule, q = rho for
    the weight rule on cosine samples, q = min(1, 2 rho mu) on uniform ones).""",
    build=_furnace(Lambertian(OPEN_ALBEDO)),
    radiance=_open_furnace_radiance,
    variances={
        "uniform": _open_var(lambda rho: np.full(3, 4.0 / 3.0)),
        "uniform-nrr": _open_var(lambda rho: np.full(3, 4.0 / 3.0)),
        "brdf": _open_var(lambda rho: np.ones(3)),
        "brdf-nrr": _open_var(lambda rho: np.ones(3)),
        "light": _open_var(lambda rho: np.full(3, 8.0 / 3.0)),
        "light-nrr": _open_var(lambda rho: np.full(3, 8.0 / 3.0)),
        "brdf-rr-albedo": _open_var(lambda rho: np.full(3, 1.0 / np.max(rho))),
        "uniform-rr-albedo": _open_var(lambda rho: np.full(3, 4.0 / 3.0 / np.max(rho))),
        # weight rule on cosine samples: q = min(1, max_c rho_c) = max rho
        "brdf-rr-weight": _open_var(lambda rho: np.full(3, 1.0 / np.max(rho))),
        # weight rule on uniform samples, w = 2 rho mu, q = min(1, max_c w_c):
        # X_c = rho_c Le 2 mu / q with probability q -> E[X^2]/(rho Le)^2 = E[4 mu^2 / q]
        "uniform-rr-weight": _open_var(lambda rho: np.full(3, _gl_moment(
            lambda mu: 4 * mu * mu / np.minimum(1.0, 2 * np.max(rho) * mu), n=200))),
        "mis-balance": _open_var(_mis_m2("balance")),
        "mis-power": _open_var(_mis_m2("power")),
    },
    tags=("furnace", "environment", "lambertian"),
))


def _closed_build(rho):
    def build(w, h):
        cam = Camera(origin=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov=60.0, width=w, height=h)
        obj = Object(Sphere((0, 0, 0), 1.0, inward=True), Lambertian((rho,) * 3), AreaEmitter(CLOSED_LE))
        return Scene(cam, (obj,))
    return build


CLOSED_LE = (1.0, 0.5, 0.25)


def _closed_entry(rho: float):
    le = np.asarray(CLOSED_LE)

    def radiance(scene, p, n, wo, k):
        return np.broadcast_to(le / (1.0 - rho), (len(p), 3))

    def geometric(power):
        # Sample = Le * (a + b N), N = number of vertices ~ Geometric(1 - rho)
        # (P(N >= k+1) = rho^k); Var N = rho / (1 - rho)^2.
        return lambda scene, m: np.broadcast_to((le**2) * power * rho / (1 - rho) ** 2,
                                                (scene.camera.height, scene.camera.width, 3)).copy()

    def truncated(scene, max_depth):
        # Without RR, a path of at most D vertices collects Le sum_{k<D} rho^k
        # (emission at every vertex reached; the camera ray's first hit is vertex 1).
        val = le * (1.0 - rho**max_depth) / (1.0 - rho)
        return np.broadcast_to(val, (scene.camera.height, scene.camera.width, 3)).copy()

    return AnalyticScene(
        name=f"closed-furnace-{rho:g}",
        summary=f"camera inside an emitting diffuse sphere, rho = {rho:g}",
        derivation=f"""Inside a closed sphere that emits Le and reflects diffusely
        with albedo rho, radiance is the same everywhere by symmetry, so
        L = Le + rho L, i.e. L = Le / (1 - rho) = Le * (1 + rho + rho^2 + ...);
        here rho = {rho:g}. With cosine sampling and survival q = rho (albedo rule)
        the throughput stays 1 and the sample is Le N, N ~ Geometric(1 - rho):
        Var = Le^2 rho / (1 - rho)^2. Explicit light sampling by area: for two
        points on a sphere cos_x = cos_y = d / 2R, so fr Le cos_x cos_y / (d^2 p_A)
        = rho Le exactly and the sample is Le + rho Le N: Var = Le^2 rho^3 / (1-rho)^2.
        A path truncated at D vertices without RR expects Le (1 - rho^D)/(1 - rho).""",
        build=_closed_build(rho),
        radiance=radiance,
        variances={"brdf-rr-albedo": geometric(1.0), "brdf-rr-weight": geometric(1.0),
                   "light-rr-albedo": geometric(rho**2), "light-rr-weight": geometric(rho**2)},
        truncated=truncated,
        tags=("furnace", "closed", "lambertian", "area-light"),
    )


for _rho in (0.5, 0.9, 0.99):
    _register(_closed_entry(_rho))


def _lossless_radiance(scene, p, n, wo, k):
    return np.broadcast_to(np.asarray(scene.environment.radiance), (len(p), 3))


_register(AnalyticScene(
    name="mirror-furnace",
    summary="perfect mirror sphere in a constant environment",
    derivation="""A mirror of reflectance 1 on a convex sphere reflects the
    uniform environment once: L = Le on every pixel. Any correct estimator is
    exact (zero variance) here without Russian roulette.""",
    build=_furnace(Mirror((1.0, 1.0, 1.0))),
    radiance=_lossless_radiance,
    tags=("furnace", "environment", "delta", "lossless"),
))

_register(AnalyticScene(
    name="dielectric-furnace",
    summary="smooth glass sphere (ior 1.5) in a constant environment",
    derivation="""A lossless dielectric sphere in a uniform environment: every
    path leaves the sphere eventually (inside a sphere the internal angle of
    incidence equals the refraction angle, so it is below the critical angle),
    the Fresnel choice between reflection and refraction has weight 1, and the
    radiance scale (eta_t/eta_i)^2 on entering cancels on leaving. L = Le.""",
    build=_furnace(Dielectric(1.5)),
    radiance=_lossless_radiance,
    tags=("furnace", "environment", "delta", "lossless", "dielectric"),
))

_register(AnalyticScene(
    name="mixture-furnace",
    summary="mixture 0.6 Lambertian(1) + 0.4 mirror in a constant environment",
    derivation="""fr = 0.6 fr_diffuse(albedo 1) + 0.4 fr_mirror(1): albedo 1 at
    every angle and the sphere is convex, so one bounce sees Le: L = Le. Picking
    one interaction in proportion to its weight and dividing by the pick
    probability keeps the estimator exact in expectation; the diffuse pick adds
    variance only with non-cosine direction sampling.""",
    build=_furnace(Mixture((Lambertian((1.0, 1.0, 1.0)), Mirror((1.0, 1.0, 1.0))), (0.6, 0.4))),
    radiance=_lossless_radiance,
    tags=("furnace", "environment", "mixture", "lossless"),
))


def _albedo_radiance(kind, param):
    def radiance(scene, p, n, wo, k):
        mu = np.clip(np.einsum("ij,ij->i", n, wo), 0.0, 1.0)
        a = cf.directional_albedo(kind, param, mu)
        return a[:, None] * np.asarray(scene.environment.radiance)[None, :]
    return radiance


_register(AnalyticScene(
    name="phong-furnace",
    summary="normalised Phong sphere (ks 1, exponent 20) in a constant environment",
    derivation="""Convex sphere, uniform environment: one bounce, L = Le A(mu_o)
    with A the directional albedo of the normalised Phong lobe at
    mu_o = cos(theta_o). A is 1 at normal incidence and falls at grazing angles
    where the lobe dips below the horizon; it is integrated by
    closed_forms.phong_albedo (lobe-frame quadrature, phi in closed form).""",
    build=_furnace(Phong((1.0, 1.0, 1.0), 20.0)),
    radiance=_albedo_radiance("phong", 20.0),
    tags=("furnace", "environment", "glossy"),
))

_register(AnalyticScene(
    name="ggx-furnace",
    summary="GGX rough conductor (alpha 0.3, F = 1) in a constant environment",
    derivation="""Convex sphere, uniform environment: L = Le A(mu_o), A the
    directional albedo of GGX with F = 1 and separable Smith shadowing
    (closed_forms.ggx_albedo, half-vector quadrature). A < 1 is the energy lost
    to single-scattering shadowing: 0.8773 at normal incidence for alpha 0.3.""",
    build=_furnace(RoughConductor(0.3)),
    radiance=_albedo_radiance("ggx", 0.3),
    tags=("furnace", "environment", "glossy", "microfacet"),
))

_register(AnalyticScene(
    name="ggx-correlated-furnace",
    summary="GGX rough conductor (alpha 0.3, F = 1, height-correlated Smith G) in a constant environment",
    derivation="""As ggx-furnace, with the height-correlated shadowing-masking
    G2 = 1 / (1 + Lambda(wo) + Lambda(wi)) in place of G1(wo) G1(wi) (Cycles 4
    and later; Heitz 2014). Equal at normal incidence (0.8773 for alpha 0.3,
    Lambda(n) = 0) and larger elsewhere, since 1 + a + b <= (1 + a)(1 + b).""",
    build=_furnace(RoughConductor(0.3, shadowing="correlated")),
    radiance=_albedo_radiance("ggx-correlated", 0.3),
    tags=("furnace", "environment", "glossy", "microfacet"),
))

_register(AnalyticScene(
    name="schlick-furnace",
    summary="GGX rough conductor (alpha 0.3, F = 1, Schlick's shadowing G) in a constant environment",
    derivation="""As ggx-furnace, with Schlick's separable shadowing term
    G1(mu) = mu / (mu (1 - alpha^2) + alpha^2) in place of Smith's (LuxCore's metal2:
    its "Schlick distribution" is GGX's D with alpha^2 = u v, and its G this one; read
    from src/slg/materials/material.cpp). At normal incidence G1 = 1 for both, so the
    albedo is 0.8773 for alpha 0.3 as for ggx-furnace; towards grazing Schlick's G
    shadows less (closed_forms.ggx_albedo with shadowing "schlick").""",
    build=_furnace(RoughConductor(0.3, shadowing="schlick")),
    radiance=_albedo_radiance("ggx-schlick", 0.3),
    tags=("furnace", "environment", "glossy", "microfacet"),
))

# ========================================================= lights over a plane
PLANE_ALBEDO = (0.8, 0.6, 0.4)


def _plane():
    return Object(Rectangle((-2.0, -2.0, 0.0), (4.0, 0.0, 0.0), (0.0, 4.0, 0.0)), Lambertian(PLANE_ALBEDO))


def _plane_camera(w, h):
    return Camera(origin=(0.0, -5.0, 3.5), target=(0.0, 0.0, 0.3), up=(0.0, 0.0, 1.0), fov=40.0, width=w, height=h)


SPHERE_LIGHT = dict(center=(0.0, 0.0, 1.0), radius=0.4, radiance=(4.0, 4.0, 4.0))


def _sphere_light_build(w, h):
    light = Object(Sphere(SPHERE_LIGHT["center"], SPHERE_LIGHT["radius"]), Black(), AreaEmitter(SPHERE_LIGHT["radiance"]))
    return Scene(_plane_camera(w, h), (_plane(), light))


def _sphere_light_radiance(scene, p, n, wo, k):
    obj = scene.objects[k]
    if k == 1:
        return _emitted(obj, n, wo)
    e = cf.sphere_light_irradiance(p, n, SPHERE_LIGHT["center"], SPHERE_LIGHT["radius"], SPHERE_LIGHT["radiance"])
    return np.asarray(PLANE_ALBEDO)[None, :] / math.pi * e


_register(AnalyticScene(
    name="sphere-light-plane",
    summary="Lambertian plane lit by a spherical light, black elsewhere",
    derivation="""A sphere light (radius r, radiance Le) wholly above the plane
    (it is, whenever it does not cut the plane) gives E = pi Le sin^2(alpha)
    cos(theta), sin(alpha) = r/d, theta the angle of its centre from the normal.
    The light is black, so nothing returns: L = rho/pi E on the plane, Le on the
    visible light, 0 elsewhere. One bounce: every estimator's direct term.""",
    build=_sphere_light_build,
    radiance=_sphere_light_radiance,
    tags=("direct", "area-light", "sphere-light"),
))

RECT_LIGHTS = (
    # corner, edge0, edge1 (edge0 x edge1 = -z: facing the plane), radiance
    ((-1.5, -0.3, 1.5), (0.0, 0.3, 0.0), (0.3, 0.0, 0.0), (50.0, 50.0, 50.0)),
    ((-0.5, -0.3, 1.5), (0.0, 0.6, 0.0), (1.0, 0.0, 0.0), (2.0, 2.0, 2.0)),
    ((0.7, -0.6, 1.5), (0.0, 1.2, 0.0), (1.2, 0.0, 0.0), (0.1, 0.2, 0.4)),
)


def _rect_build(w, h):
    objs = [_plane()]
    for c, e0, e1, le in RECT_LIGHTS:
        objs.append(Object(Rectangle(c, e0, e1), Black(), AreaEmitter(le)))
    return Scene(_plane_camera(w, h), tuple(objs))


def _rect_radiance(scene, p, n, wo, k):
    obj = scene.objects[k]
    if k > 0:
        return _emitted(obj, n, wo)
    e = np.zeros((len(p), 3))
    for o in scene.objects[1:]:
        e += cf.polygon_irradiance(p, n, o.shape.vertices(), o.emitter.radiance)
    return np.asarray(PLANE_ALBEDO)[None, :] / math.pi * e


_register(AnalyticScene(
    name="rect-lights-plane",
    summary="Lambertian plane under three coplanar rectangle lights of very different power",
    derivation="""Three one-sided rectangular lights in the plane z = 1.5 face
    down; coplanar lights cannot shadow one another from below, so the
    irradiance is the sum of Lambert's polygon formula over the lights,
    E = sum_l (Le_l / 2) sum_i gamma_i n.(v_i x v_i+1)/|v_i x v_i+1|, and
    L = rho/pi E on the plane. Powers pi A Le differ by ~15x: the scene that
    separates uniform from power-proportional light selection.""",
    build=_rect_build,
    radiance=_rect_radiance,
    tags=("direct", "area-light", "multi-light"),
))

DISK_LIGHT = dict(center=(0.0, 0.0, 1.0), radius=0.5, radiance=(3.0, 3.0, 3.0))


def _disk_build(w, h):
    light = Object(Disk(DISK_LIGHT["center"], (0.0, 0.0, -1.0), DISK_LIGHT["radius"]), Black(), AreaEmitter(DISK_LIGHT["radiance"]))
    return Scene(_plane_camera(w, h), (_plane(), light))


def _disk_radiance(scene, p, n, wo, k):
    obj = scene.objects[k]
    if k == 1:
        return _emitted(obj, n, wo)
    c = np.asarray(DISK_LIGHT["center"])
    h = c[2] - p[:, 2]
    s = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
    f = cf.parallel_disk_view_factor(h, s, DISK_LIGHT["radius"])
    return np.asarray(PLANE_ALBEDO)[None, :] * (f[:, None] * np.asarray(DISK_LIGHT["radiance"])[None, :])


_register(AnalyticScene(
    name="disk-light-plane",
    summary="Lambertian plane under a parallel one-sided disk light",
    derivation="""A disk light parallel to the plane at height h, radius r,
    seen from a point at radial offset s: configuration factor
    F = 1/2 [1 - (h^2 + s^2 - r^2) / sqrt((h^2 + s^2 + r^2)^2 - 4 r^2 s^2)],
    E = pi Le F and L = rho/pi E = rho Le F on the plane; the disk's back is
    black, its front faces the plane only.""",
    build=_disk_build,
    radiance=_disk_radiance,
    tags=("direct", "area-light", "disk-light"),
))


def _point_build(w, h):
    cam = Camera(origin=(0.0, 0.2, 0.3), target=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov=60.0, width=w, height=h)
    obj = Object(Sphere((0, 0, 0), 1.0, inward=True), Lambertian((0.5, 0.5, 0.5)))
    return Scene(cam, (obj,), None, (PointLight((0.0, 0.0, 0.0), (math.pi,) * 3),))


_register(AnalyticScene(
    name="point-light-sphere",
    summary="point light (I = pi) at the centre of a diffuse sphere (rho 0.5): L = 1",
    derivation="""pbrt-v4's analytic test scene. A point light of intensity I at
    the centre of a sphere of radius R gives uniform irradiance E0 = I / R^2; by
    symmetry the radiance B of the wall is uniform and B = rho/pi E0 + rho B, so
    B = rho I / (pi R^2 (1 - rho)) = 0.5 pi / (pi 0.5) = 1 for rho 0.5, I = pi,
    R = 1. Only light sampling can reach a point light.""",
    build=_point_build,
    radiance=lambda scene, p, n, wo, k: np.ones((len(p), 3)),
    tags=("closed", "point-light", "delta-light"),
))
