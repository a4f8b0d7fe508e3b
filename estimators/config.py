"""EstimatorConfig: the validated description of one path-tracing estimator."""
from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["EstimatorConfig", "ConfigError", "FAULTS", "EDGE_FAULTS"]


class ConfigError(ValueError):
    """An estimator option is out of range; the message names it."""


_CHOICES = {
    "direction": ("uniform", "brdf"),
    "emission": ("implicit", "explicit", "mis"),
    "heuristic": ("balance", "power"),
    "light_pick": ("all", "uniform", "power"),
    "sphere_sampling": ("area", "solid_angle"),
    "rr": ("none", "albedo", "weight", "throughput"),
    "pixel": ("center", "box"),
    "dtype": ("float64", "float32"),
    "kernel": ("auto", "general", "fast"),
    "fault": (None, "no-rr-division", "no-cos", "light-pdf-x2", "mis-ignores-pick", "cosine-as-uniform",
              "no-env-weight", "absolute-ray-offset", "cone-pdf-float32", "pick-past-end"),
}

FAULTS = {
    "no-rr-division": "Russian roulette survivors are not divided by q",
    "no-cos": "the cosine factor is left out of uniform-hemisphere and light-sample weights",
    "light-pdf-x2": "the light-sampling pdf is off by a factor of 2",
    "mis-ignores-pick": "MIS weights of BSDF hits leave out the light-selection probability",
    "cosine-as-uniform": "cosine-sampled directions are weighted as if sampled uniformly",
    "no-env-weight": "emission from the environment ignores the MIS weight (always 1)",
}

EDGE_FAULTS = {
    "absolute-ray-offset": "rays leave surfaces 1e-4 out whatever the scene's scale (a fixed epsilon)",
    "cone-pdf-float32": "the solid angle 1 - cos(theta_max) of a sphere light is computed in float32 (0 for "
                        "r / d below ~3e-4: the cone pdf overflows)",
    "pick-past-end": "the light pick looks u up in the running sum of the pick table without clamping: u above "
                     "its last entry (which rounds below 1) reads a probability of 0 past the table's end",
}
"""Faults that show only at the numerical edges (``furnace stress``): each must be caught by the
stress family aimed at it and by no other check. Planted in the general loop only (the fast
kernel refuses them)."""



@dataclass(frozen=True)
class EstimatorConfig:
    """One estimator of the rendering equation.

    direction
        ``uniform``: uniform hemisphere sampling, weight 2 pi fr cos;
        ``brdf``: importance sampling of the material (cosine for Lambertian,
        the lobe for Phong, visible normals for GGX; delta lobes always).
    emission
        ``implicit``: emission counted where a sampled ray hits a light;
        ``explicit``: a shadow ray to a point chosen on a light at every
        non-delta vertex (emission then counted only from the camera and after
        delta bounces); ``mis``: both, combined with ``heuristic``.
    light_pick
        with several lights: one shadow ray to each (``all``), or one light
        chosen uniformly or in proportion to its power; the choice
        probability multiplies the light pdf (so it enters the MIS weights).
    sphere_sampling
        sphere lights sampled uniformly by ``area`` or, from outside, by the
        ``solid_angle`` they subtend (cone sampling).
    rr
        Russian roulette from vertex ``rr_depth`` on: ``albedo`` (q = the
        material's albedo, before sampling), ``weight`` (q = min(1, max
        fr cos / p) after sampling), ``throughput`` (q = min(max beta, 0.95),
        Mitsuba's rule), or ``none`` (paths stop at ``max_depth``: truncation
        bias). Survivors are divided by q; with ``mis_rr`` the BSDF pdf in the
        MIS weights is q p_b, the density of actually continuing that way.
    max_depth
        the most vertices a path may have (None: unbounded, needs RR).
    force_u
        the stress test of random numbers at the ends of [0, 1): with
        probability 1/16 each uniform the tracer draws (film offsets, lobes,
        light points, light picks, roulette) is replaced by 1 - 2^-force_u
        (0 for force_u = 0), or by the largest value below 1 of the dtype
        when that rounds to 1 (float32: 1 - 2^-24). The image then no longer
        has the closed form as its expectation; what is tested is that every
        sample stays finite, non-negative and bounded. None: plain uniforms.
    kernel
        ``auto``: the struct-of-arrays kernel of :mod:`estimators.fast` where
        the scene is in its class (Lambertian or black surfaces, area lights
        only), else the general loop; ``general`` or ``fast`` to force one
        (``fast`` on a scene outside its class is an error).
    """

    direction: str = "brdf"
    emission: str = "mis"
    heuristic: str = "power"
    light_pick: str = "power"
    sphere_sampling: str = "area"
    rr: str = "throughput"
    rr_depth: int = 5
    mis_rr: bool = True
    max_depth: int | None = None
    pixel: str = "box"
    dtype: str = "float64"
    chunk: int = 1 << 15
    specialise: bool = True
    kernel: str = "auto"
    fault: str | None = None
    force_u: int | None = None

    def __post_init__(self):
        for name, allowed in _CHOICES.items():
            v = getattr(self, name)
            if v not in allowed:
                raise ConfigError(f"EstimatorConfig.{name} must be one of {', '.join(allowed)}; got {v!r}")
        for name in ("rr_depth", "chunk"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"EstimatorConfig.{name} must be an integer >= 1, got {v!r}")
        if self.max_depth is not None and (isinstance(self.max_depth, bool) or not isinstance(self.max_depth, int)
                                           or self.max_depth < 1):
            raise ConfigError(f"EstimatorConfig.max_depth must be None or an integer >= 1, got {self.max_depth!r}")
        if self.rr == "none" and self.max_depth is None:
            raise ConfigError("EstimatorConfig.max_depth must be set when rr='none' (paths would never end)")
        if self.force_u is not None and (isinstance(self.force_u, bool) or not isinstance(self.force_u, int)
                                         or not 0 <= self.force_u <= 53):
            raise ConfigError(f"EstimatorConfig.force_u must be None or an integer in [0, 53], got {self.force_u!r}")
        if not isinstance(self.mis_rr, bool):
            raise ConfigError(f"EstimatorConfig.mis_rr must be a bool, got {self.mis_rr!r}")

    def replace(self, **kw) -> "EstimatorConfig":
        return replace(self, **kw)

    @property
    def uses_light_sampling(self) -> bool:
        return self.emission in ("explicit", "mis")
