"""What theory says about an estimator on a scene, where it can say it.

``second_moment_growth`` is the factor by which a path's second moment grows
per bounce in the stationary regime of a closed diffuse furnace (albedo rho).
Below 1 the per-sample variance is finite; at or above 1 it is infinite and
a batch-means t test is not calibrated (the estimator is still unbiased, but
its batch means are not asymptotically normal).
"""
from __future__ import annotations


import numpy as np

from .config import EstimatorConfig


def _gl(f, n=400):
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = 0.5 * (x + 1), 0.5 * w
    return float(np.sum(w * f(x)))


def second_moment_growth(rho: float, cfg: EstimatorConfig) -> float:
    """E[(w/q)^2 q] per bounce for a Lambertian wall of albedo rho.

    Cosine sampling has w = rho. Uniform sampling has w = 2 rho mu with mu
    uniform on [0, 1]. Survival rules: albedo q = rho; weight q = min(1, w);
    throughput q = min(beta w, 0.95) with beta -> 1 in the stationary regime
    when q < 0.95 is reachable, else beta grows and q = 0.95."""
    if cfg.rr == "none":
        return 0.0  # truncated: finite
    cap = 0.95
    if cfg.direction == "brdf":
        if cfg.rr in ("albedo", "weight"):
            return rho
        return rho if rho < cap else rho * rho / cap
    if cfg.rr == "albedo":
        return 4 * rho / 3
    if cfg.rr == "weight":
        return _gl(lambda mu: (2 * rho * mu) * np.maximum(2 * rho * mu, 1.0))
    return _gl(lambda mu: (2 * rho * mu) * np.maximum(2 * rho * mu / cap, 1.0))


def finite_variance(scene, cfg: EstimatorConfig) -> tuple[bool, str]:
    """False (with the reason) where theory says the per-sample variance is infinite."""
    objs = scene.objects
    if len(objs) == 1 and objs[0].shape.kind == "sphere" and objs[0].shape.inward \
            and objs[0].material.kind == "lambertian":
        rho = max(objs[0].material.albedo)
        g = second_moment_growth(rho, cfg)
        if g >= 1.0:
            return False, (f"infinite variance: second moment grows by {g:.3f} per bounce "
                           f"(rho {rho:g}, {cfg.direction} sampling, RR '{cfg.rr}')")
    return True, ""


# ------------------------------------------------------------------ exactness
def _deterministic_weight(material) -> bool:
    """Whether BSDF sampling of ``material`` gives every sampled direction the same
    throughput weight: a cosine-sampled Lambertian (weight = albedo), a mirror (its
    reflectance), a smooth dielectric (reflection 1, refraction 1/eta^2 on entering and
    eta^2 on leaving, so the product over a path that leaves the body again is 1), and a
    mixture of such components with equal weights and no absorption (picking a component
    then changes nothing)."""
    k = material.kind
    if k in ("lambertian", "mirror", "dielectric"):
        return True
    if k == "mixture":
        rgb = {c.albedo if c.kind == "lambertian" else c.reflectance if c.kind == "mirror" else (1.0, 1.0, 1.0)
               for c in material.components if c.kind in ("lambertian", "mirror", "dielectric")}
        return (all(_deterministic_weight(c) for c in material.components) and len(rgb) == 1
                and abs(sum(material.weights) - 1.0) <= 1e-12)
    return False


def _scatters_once(material) -> bool:
    """Pure reflection by delta lobes: on a convex body the reflected ray escapes at once."""
    if material.kind == "mixture":
        return all(_scatters_once(c) for c in material.components)
    return material.kind == "mirror"


def _environment_furnace(scene) -> bool:
    """One convex (outward sphere) object, lit only by a uniform environment."""
    objs = scene.objects
    return (scene.environment is not None and not scene.point_lights and len(objs) == 1
            and objs[0].shape.kind == "sphere" and not objs[0].shape.inward and objs[0].emitter is None)


def _closed_diffuse_furnace(scene) -> bool:
    """The camera inside one inward, emitting, Lambertian sphere, nothing else."""
    objs = scene.objects
    if scene.environment is not None or scene.point_lights or len(objs) != 1:
        return False
    o = objs[0]
    inside = float(np.linalg.norm(np.subtract(scene.camera.origin, o.shape.center))) < o.shape.radius \
        if o.shape.kind == "sphere" else False
    return o.shape.kind == "sphere" and o.shape.inward and o.emitter is not None \
        and o.material.kind == "lambertian" and inside


def exact(scene, cfg: EstimatorConfig) -> tuple[bool, str]:
    """Whether theory says ``cfg`` has zero variance on ``scene`` (every sample equals the
    closed form), with the reason. Sufficient conditions, derived from the scene's structure:

    * a convex object in a uniform environment, BSDF sampling without light sampling or RR,
      and a material whose sampled weight is deterministic (:func:`_deterministic_weight`):
      every path collects its weight times Le;
    * a convex mirror in a uniform environment, whatever the technique (light sampling does
      not apply at a delta vertex), as long as RR does not act at the one scattering vertex;
    * the closed diffuse furnace without RR, with cosine (BSDF) sampling: the throughput is
      rho^k; explicit light sampling by area gives rho Le per vertex (cos_x = cos_y = d / 2R);
      and from a point of the sphere both techniques have the same density,
      cos_x / pi = d / (2 pi R) = d^2 / (cos_y 4 pi R^2), so every MIS weight is 1/2 (balance
      and power alike) and every term constant. (A sphere seen from inside is always sampled
      by area: ``tracer.cone_sampled``.)
    """
    if _environment_furnace(scene):
        mat = scene.objects[0].material
        if cfg.rr == "none" and cfg.direction == "brdf" and cfg.emission == "implicit" and _deterministic_weight(mat):
            return True, "BSDF sampling with a deterministic weight, every path escapes to the environment"
        rr_idle = cfg.rr == "none" or cfg.rr_depth > 1
        if _scatters_once(mat) and rr_idle and (cfg.max_depth is None or cfg.max_depth >= 2):
            return True, "one delta reflection, then the environment; RR does not act before"
    if _closed_diffuse_furnace(scene) and cfg.rr == "none" and cfg.direction == "brdf":
        return True, "closed diffuse furnace without RR: every technique's term is constant"
    return False, ""


def _transmits(material) -> bool:
    if material.kind == "mixture":
        return any(_transmits(c) for c in material.components)
    return material.kind == "dielectric"


def single_bounce(scene) -> bool:
    """Whether every path's contribution is settled at its first scattering vertex (so a
    direct-lighting integrator must match the closed form): at most one object scatters light,
    it neither transmits nor can see itself (a convex body seen from outside, or a flat
    surface), and every other object is black."""
    scattering = [o for o in scene.objects if o.material.kind != "black"]
    if len(scattering) > 1:
        return False
    if not scattering:
        return True
    o = scattering[0]
    if _transmits(o.material):
        return False
    return o.shape.kind in ("rectangle", "disk") or (o.shape.kind == "sphere" and not o.shape.inward)


def has_delta(scene) -> bool:
    """Whether some material has a delta lobe (mirror, smooth dielectric)."""
    from analytic_scenes.model import DELTA_KINDS

    def delta(m):
        if m.kind == "mixture":
            return any(delta(c) for c in m.components)
        return m.kind in DELTA_KINDS
    return any(delta(o.material) for o in scene.objects)
