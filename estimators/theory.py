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
