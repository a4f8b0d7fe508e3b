"""Sampling techniques as triples of pure array functions.

``sample_x(u...) -> samples``, ``pdf_x(...) -> density``, ``invert_x(samples) -> u``.
Every pdf names its measure: ``_sa`` per unit solid angle, ``_area`` per unit
area, ``_pmf`` a probability mass. Directions in local frames have z along the
axis (normal, lobe axis or cone axis).
"""
from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
INV_PI = 1.0 / math.pi
INV_TWO_PI = 1.0 / TWO_PI
INV_FOUR_PI = 1.0 / (4.0 * math.pi)


def _stack(x, y, z):
    return np.stack([x, y, z], axis=-1)


# ----------------------------------------------------- uniform hemisphere
def sample_uniform_hemisphere(u1, u2):
    """z = u1 (cos theta uniform), phi = 2 pi u2."""
    z = u1
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = TWO_PI * u2
    return _stack(r * np.cos(phi), r * np.sin(phi), z)


def pdf_uniform_hemisphere_sa(cos_theta):
    """1 / (2 pi) per steradian on the upper hemisphere, 0 below."""
    return np.where(cos_theta > 0, INV_TWO_PI, 0.0)


def invert_uniform_hemisphere(w):
    return w[..., 2], np.mod(np.arctan2(w[..., 1], w[..., 0]), TWO_PI) / TWO_PI


# ------------------------------------------------------ cosine hemisphere
def sample_cosine_hemisphere(u1, u2):
    """Malley's method: r = sqrt(u1), phi = 2 pi u2, z = sqrt(1 - u1)."""
    r = np.sqrt(u1)
    phi = TWO_PI * u2
    return _stack(r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u1)))


def pdf_cosine_hemisphere_sa(cos_theta):
    """cos(theta) / pi per steradian, 0 below the horizon."""
    return np.maximum(cos_theta, 0.0) * INV_PI


def invert_cosine_hemisphere(w):
    return w[..., 0] ** 2 + w[..., 1] ** 2, np.mod(np.arctan2(w[..., 1], w[..., 0]), TWO_PI) / TWO_PI


# ------------------------------------------------------------- Phong lobe
def sample_phong_lobe(u1, u2, exponent):
    """cos(alpha) = u1^(1/(n+1)) about the lobe axis (local z)."""
    c = u1 ** (1.0 / (exponent + 1.0))
    s = np.sqrt(np.maximum(0.0, 1.0 - c * c))
    phi = TWO_PI * u2
    return _stack(s * np.cos(phi), s * np.sin(phi), c)


def pdf_phong_lobe_sa(cos_alpha, exponent):
    """(n+1)/(2 pi) cos^n(alpha) per steradian, 0 for cos(alpha) <= 0."""
    c = np.maximum(cos_alpha, 0.0)
    return (exponent + 1.0) * INV_TWO_PI * c**exponent


def invert_phong_lobe(w, exponent):
    return np.maximum(w[..., 2], 0.0) ** (exponent + 1.0), np.mod(np.arctan2(w[..., 1], w[..., 0]), TWO_PI) / TWO_PI


# ------------------------------------------------------------------- GGX
def ggx_d(m_z, alpha):
    """GGX density of microfacet normals, per steradian of m (projected: int D cos = 1)."""
    c2 = m_z * m_z
    a2 = alpha * alpha
    den = c2 * (a2 - 1.0) + 1.0
    return np.where(m_z > 0, a2 / (math.pi * den * den), 0.0)


def ggx_g1(w_z, alpha):
    """Smith masking G1 for GGX: 2 / (1 + sqrt(1 + alpha^2 tan^2 theta))."""
    # (the floor is the dtype's smallest normal: 1e-300 is 0 in float32, and 1 / 0 warns)
    c2 = np.maximum(w_z * w_z, np.finfo(np.result_type(w_z, np.float32)).tiny)
    t2 = np.maximum(1.0 - c2, 0.0) / c2
    return np.where(w_z > 0, 2.0 / (1.0 + np.sqrt(1.0 + alpha * alpha * t2)), 0.0)


def sample_ggx_visible_normal(wo, u1, u2, alpha):
    """Heitz 2018, "Sampling the GGX distribution of visible normals": a
    microfacet normal m with density D_wo(m) = G1(wo) max(0, wo.m) D(m) / wo_z."""
    vh = _stack(alpha * wo[..., 0], alpha * wo[..., 1], wo[..., 2])
    vh = vh / np.linalg.norm(vh, axis=-1, keepdims=True)
    lensq = vh[..., 0] ** 2 + vh[..., 1] ** 2
    inv = np.where(lensq > 0, 1.0 / np.sqrt(np.where(lensq > 0, lensq, 1.0)), 0.0)
    t1 = np.where(lensq[..., None] > 0, _stack(-vh[..., 1] * inv, vh[..., 0] * inv, np.zeros_like(lensq)),
                  _stack(np.ones_like(lensq), np.zeros_like(lensq), np.zeros_like(lensq)))
    t2 = np.cross(vh, t1)
    r = np.sqrt(u1)
    phi = TWO_PI * u2
    p1 = r * np.cos(phi)
    p2 = r * np.sin(phi)
    s = 0.5 * (1.0 + vh[..., 2])
    p2 = (1.0 - s) * np.sqrt(np.maximum(0.0, 1.0 - p1 * p1)) + s * p2
    p3 = np.sqrt(np.maximum(0.0, 1.0 - p1 * p1 - p2 * p2))
    nh = p1[..., None] * t1 + p2[..., None] * t2 + p3[..., None] * vh
    m = _stack(alpha * nh[..., 0], alpha * nh[..., 1], np.maximum(nh[..., 2], 0.0))
    return m / np.linalg.norm(m, axis=-1, keepdims=True)


def pdf_ggx_visible_normal_sa(wo, m, alpha):
    """D_wo(m) per steradian of m."""
    wom = np.einsum("...i,...i->...", wo, m)
    return ggx_g1(wo[..., 2], alpha) * np.maximum(wom, 0.0) * ggx_d(m[..., 2], alpha) / np.maximum(wo[..., 2], 1e-300)


# ----------------------------------------------------------------- sphere
def sample_uniform_sphere(u1, u2):
    z = 1.0 - 2.0 * u1
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = TWO_PI * u2
    return _stack(r * np.cos(phi), r * np.sin(phi), z)


def pdf_uniform_sphere_sa(n):
    """1 / (4 pi) per steradian."""
    return np.full(np.shape(n), INV_FOUR_PI)


def invert_uniform_sphere(w):
    return (1.0 - w[..., 2]) / 2.0, np.mod(np.arctan2(w[..., 1], w[..., 0]), TWO_PI) / TWO_PI


# ------------------------------------------------------------------- cone
def sample_cone(u1, u2, cos_max):
    """Uniform direction in the cone cos(theta) >= cos_max about local z."""
    z = 1.0 - u1 * (1.0 - cos_max)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = TWO_PI * u2
    return _stack(r * np.cos(phi), r * np.sin(phi), z)


def pdf_cone_sa(cos_theta, cos_max):
    """1 / (2 pi (1 - cos_max)) per steradian inside the cone, 0 outside."""
    return np.where(cos_theta >= cos_max, 1.0 / (TWO_PI * (1.0 - cos_max)), 0.0)


def invert_cone(w, cos_max):
    return (1.0 - w[..., 2]) / (1.0 - cos_max), np.mod(np.arctan2(w[..., 1], w[..., 0]), TWO_PI) / TWO_PI


# --------------------------------------------------------- area sampling
def sample_sphere_area(u1, u2, center, radius):
    """Uniform point on a sphere surface; pdf 1 / (4 pi r^2) per unit area."""
    return np.asarray(center) + radius * sample_uniform_sphere(u1, u2)


def pdf_sphere_area(radius):
    return 1.0 / (4.0 * math.pi * radius * radius)


def sample_parallelogram_area(u1, u2, corner, edge0, edge1):
    """corner + u1 edge0 + u2 edge1; pdf 1 / |edge0 x edge1| per unit area."""
    return np.asarray(corner) + u1[..., None] * np.asarray(edge0) + u2[..., None] * np.asarray(edge1)


def pdf_parallelogram_area(area):
    return 1.0 / area


def invert_parallelogram(p, corner, edge0, edge1):
    e0, e1 = np.asarray(edge0, float), np.asarray(edge1, float)
    g = np.array([[e0 @ e0, e0 @ e1], [e0 @ e1, e1 @ e1]])
    q = p - np.asarray(corner)
    st = np.linalg.solve(g, np.stack([q @ e0, q @ e1]))
    return st[0], st[1]


def sample_disk_area(u1, u2):
    """Uniform point on the unit disk (polar: r = sqrt(u1)); pdf 1/pi per unit area."""
    r = np.sqrt(u1)
    phi = TWO_PI * u2
    return np.stack([r * np.cos(phi), r * np.sin(phi)], axis=-1)


def pdf_disk_area(radius=1.0):
    return 1.0 / (math.pi * radius * radius)


def invert_disk(p):
    return p[..., 0] ** 2 + p[..., 1] ** 2, np.mod(np.arctan2(p[..., 1], p[..., 0]), TWO_PI) / TWO_PI


# ------------------------------------------------------ discrete choice
def light_pick_pmf(powers, mode: str):
    """Selection probabilities: ``uniform`` 1/n each, ``power`` proportional to power."""
    powers = np.asarray(powers, dtype=float)
    total = 0.0
    for p in powers.tolist():                  # (a fixed order: the same last bit on every machine)
        total += p
    if mode == "uniform" or total <= 0:
        return np.full(len(powers), 1.0 / len(powers))
    if mode == "power":
        return powers / total
    raise ValueError(f"light pick mode must be 'uniform' or 'power', got {mode!r}")


FORCED_FRACTION = 1.0 / 16.0
"""The share of uniforms replaced by an end of [0, 1) under ``EstimatorConfig.force_u``."""


def forced_value(k: int, dtype) -> float:
    """1 - 2^-k in ``dtype`` (0 for k = 0), or the dtype's largest value below 1 where
    1 - 2^-k would round to 1 (float32 keeps 24 bits: 1 - 2^-53 becomes 1 - 2^-24)."""
    t = np.dtype(dtype).type
    v = t(1.0 - 2.0 ** -k) if k else t(0.0)
    return v if v < t(1.0) else np.nextafter(t(1.0), t(0.0))


def force_ends(u, k: int, rng):
    """``u`` (in place) with each value replaced, with probability ``FORCED_FRACTION`` and
    independently, by ``forced_value(k)``; the choice is drawn from ``rng``'s bit stream."""
    mask = rng.random(np.shape(u)) < FORCED_FRACTION
    u[mask] = forced_value(k, u.dtype)
    return u


class ForcedEnds:
    """A ``numpy.random.Generator`` stand-in for the general loop whose ``random`` forces
    ends (:func:`force_ends`); everything else is the generator's."""

    def __init__(self, rng, k: int):
        self._rng, self.k = rng, k

    def random(self, size=None, dtype=np.float64):
        u = np.asarray(self._rng.random(size, dtype=dtype))
        if u.ndim == 0:
            return u.dtype.type(forced_value(self.k, u.dtype) if self._rng.random() < FORCED_FRACTION else u)
        return force_ends(u, self.k, self._rng)

    def __getattr__(self, name):
        return getattr(self._rng, name)


def sample_discrete(u, pmf):
    """Index i with probability pmf[i] (inverse cdf); returns (index, pmf[index])."""
    cdf = np.cumsum(pmf)
    cdf[-1] = 1.0
    idx = np.minimum(np.searchsorted(cdf, u, side="right"), len(pmf) - 1)
    return idx, np.asarray(pmf)[idx]


def invert_discrete(idx, pmf, frac=0.5):
    """A u that maps to index idx (frac in [0,1) places it inside the bin)."""
    cdf = np.concatenate([[0.0], np.cumsum(pmf)])
    return cdf[idx] + frac * (cdf[idx + 1] - cdf[idx])


SRGB_LUMINANCE = (0.2126, 0.7152, 0.0722)
"""The Y row of colour-science's sRGB RGB -> XYZ matrix (``colour.RGB_COLOURSPACES["sRGB"]``,
IEC 61966-2-1's rounded Rec. 709 coefficients), bit for bit: tests/estimators/test_sampling.py
reads it from colour-science and compares. A constant, not an import: importing colour costs
1.1-2 s, once in every process that builds a tracer for a scene of several lights (each render
worker, each ``cmd:``-style renderer process), 8% of a diagnosis of rect-lights-plane."""


def luminance_weights() -> np.ndarray:
    """Rec. 709 / sRGB luminance weights (the Y row of RGB -> XYZ, :data:`SRGB_LUMINANCE`)."""
    return np.array(SRGB_LUMINANCE)


# ------------------------------------------------------------- frames
def frame_from_normal(n):
    """Branchless orthonormal basis (Duff et al. 2017): returns t, b with (t, b, n) right-handed."""
    sign = np.where(n[..., 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[..., 2])
    b = n[..., 0] * n[..., 1] * a
    t = _stack(1.0 + sign * n[..., 0] ** 2 * a, sign * b, -sign * n[..., 0])
    bt = _stack(b, sign + n[..., 1] ** 2 * a, -n[..., 1])
    return t, bt


def to_world(local, t, b, n):
    return local[..., 0:1] * t + local[..., 1:2] * b + local[..., 2:3] * n


def to_local(w, t, b, n):
    return _stack(np.einsum("...i,...i->...", w, t), np.einsum("...i,...i->...", w, b),
                  np.einsum("...i,...i->...", w, n))
