"""Closed forms used by the analytic references.

Each function states the quantity, its measure and where it comes from.
"""
from __future__ import annotations

import hashlib
import math
import os
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np


def gauss_legendre(n: int, a: float = -1.0, b: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [a, b]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


# ----------------------------------------------------------- irradiance
def sphere_light_irradiance(points, normals, center, radius, radiance):
    """Irradiance at surface points from a uniform spherical emitter.

    A sphere of radiance Le subtending half-angle alpha (sin alpha = r/d)
    whose centre is at angle theta from the normal and *entirely above the
    horizon* (theta + alpha <= pi/2) gives E = pi Le sin^2(alpha) cos(theta):
    the projected solid angle of a cap is pi sin^2 alpha times the cosine of
    its axis (Snyder 1996, "Area light sources for real-time graphics";
    the sphere-to-element configuration factor F = (r/d)^2 cos theta).
    Returns E per point (N,) times radiance broadcast to (N, 3).
    """
    v = np.asarray(center)[None, :] - points
    d2 = np.einsum("ij,ij->i", v, v)
    d = np.sqrt(d2)
    cos_t = np.einsum("ij,ij->i", v, normals) / d
    sin2 = radius**2 / d2
    if np.any(cos_t * d < radius * (1 - 1e-12)):
        raise ValueError("sphere light is not entirely above the horizon of every point")
    return (math.pi * sin2 * cos_t)[:, None] * np.asarray(radiance)[None, :]


def polygon_irradiance(points, normals, vertices, radiance):
    """Irradiance from a uniform Lambertian polygon (Lambert's formula).

    E = (Le / 2) sum_i gamma_i  n . (v_i x v_{i+1}) / |v_i x v_{i+1}|, with v_i
    the unit vectors to the vertices and gamma_i the angle between consecutive
    ones (Lambert 1760; Arvo 1995, "Applications of irradiance tensors").
    Valid when the polygon lies entirely above the tangent plane. The absolute
    value makes it independent of vertex order; one-sidedness is the caller's.
    """
    v = np.asarray(vertices, dtype=float)[None, :, :] - points[:, None, :]
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    total = np.zeros(len(points))
    k = v.shape[1]
    for i in range(k):
        a, b = v[:, i], v[:, (i + 1) % k]
        c = np.cross(a, b)
        cn = np.linalg.norm(c, axis=1)
        gamma = np.arctan2(cn, np.einsum("ij,ij->i", a, b))
        total += gamma * np.einsum("ij,ij->i", c, normals) / cn
    return (0.5 * np.abs(total))[:, None] * np.asarray(radiance)[None, :]


def parallel_disk_view_factor(h, s, r):
    """Configuration factor from a differential element to a parallel,
    coaxially offset disk: the element faces the disk at height h, radial
    offset s from the axis, disk radius r.

    F = 1/2 [1 - (h^2 + s^2 - r^2) / sqrt((h^2 + s^2 + r^2)^2 - 4 r^2 s^2)]
    (Howell, Menguc & Siegel, *Thermal Radiation Heat Transfer*, catalogue of
    configuration factors, "plane element to parallel circular disk").
    The irradiance is E = pi Le F.
    """
    h, s = np.asarray(h, float), np.asarray(s, float)
    z = h * h + s * s + r * r
    return 0.5 * (1.0 - (h * h + s * s - r * r) / np.sqrt(z * z - 4.0 * r * r * s * s))


def parallel_rectangle_corner_view_factor(a, b, c):
    """Configuration factor from a differential element to a parallel
    rectangle a x b at distance c, the element's normal through one corner:
    F = 1/(2 pi) [A/sqrt(1+A^2) atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))],
    A = a/c, B = b/c (Howell's catalogue, "plane element to parallel rectangle,
    normal to element passes through corner of rectangle")."""
    A, B = a / c, b / c
    sa, sb = math.sqrt(1 + A * A), math.sqrt(1 + B * B)
    return (A / sa * math.atan(B / sa) + B / sb * math.atan(A / sb)) / (2 * math.pi)


# ----------------------------------------------------------- BRDF albedos
def phong_albedo(mu_o, exponent: float, n_nodes: int = 24):
    """Directional albedo of the normalised Phong lobe with ks = 1,
    A(mu_o) = int fr cos(theta_i) d omega_i, integrated in the *lobe frame*
    (c = cos alpha around the mirror direction r, phi around r).

    fr = (n+2)/(2 pi) c^n, and wi.N = c mu_o + sqrt(1-c^2) sin(theta_o) cos(phi),
    so the phi integral of max(0, wi.N) has the closed form
    2 (a acos(-a/b) + sqrt(b^2 - a^2)) (a = c mu_o, b = sqrt(1-c^2) sin theta_o),
    or 2 pi a when the whole circle is above the horizon (c >= sin theta_o).
    The remaining 1-D integral over c is composite Gauss-Legendre on panels
    split at that kink, c* = sin(theta_o), and at c = 1 - 2^-j (j = 1 .. log2 n
    + 24): the lobe c^n has width ~1 / n next to c = 1, so panels halving
    towards 1 resolve it for any exponent (a single rule over [0, 1] gave
    A(1) = 0.25 instead of 1 at n = 1e5). Exact (1) at normal incidence to
    rounding; agrees with a 4000-node single rule to 1e-10 for n <= 1e3.
    """
    mu_o = np.atleast_1d(np.asarray(mu_o, dtype=float))
    n = float(exponent)
    x, w = np.polynomial.legendre.leggauss(n_nodes)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    levels = min(52, int(math.ceil(math.log2(max(n, 2.0)))) + 24)
    towards_one = 1.0 - 2.0 ** -np.arange(1, levels + 1)
    out = np.empty(len(mu_o))
    for k, mu in enumerate(mu_o):
        sin_o = math.sqrt(max(0.0, 1.0 - mu * mu))
        brk = np.unique(np.concatenate([[0.0, 1.0, sin_o], towards_one]))
        lo, hi = brk[:-1], brk[1:]
        c = lo[:, None] + (hi - lo)[:, None] * x[None, :]
        wt = (hi - lo)[:, None] * w[None, :]
        a = c * mu
        b = np.sqrt(np.maximum(0.0, 1.0 - c * c)) * sin_o
        r = np.clip(-a / np.maximum(b, 1e-300), -1.0, 1.0)
        clipped = 2.0 * (a * np.arccos(r) + np.sqrt(np.maximum(0.0, b * b - a * a)))
        inner = np.where((hi <= sin_o)[:, None], clipped, 2.0 * math.pi * a)
        out[k] = np.sum(wt * c**n * inner)
    return (n + 2) / (2 * math.pi) * out


def ggx_d(cos_m, alpha):
    """GGX normal distribution D(m), per unit projected... per unit solid angle of m."""
    c2 = cos_m * cos_m
    t2 = (1 - c2) / np.maximum(c2, 1e-300)
    return 1.0 / (math.pi * alpha**2 * c2 * c2 * (1 + t2 / alpha**2) ** 2)


def ggx_g1(cos_t, alpha):
    """Smith masking for GGX, G1(w) = 2 / (1 + sqrt(1 + alpha^2 tan^2 theta))."""
    c2 = np.clip(cos_t * cos_t, 1e-300, 1.0)
    return 2.0 / (1.0 + np.sqrt(1.0 + alpha**2 * (1 - c2) / c2))


def ggx_lambda(cos_t, alpha):
    """Smith's Lambda for GGX, (sqrt(1 + alpha^2 tan^2 theta) - 1) / 2 (so G1 = 1 / (1 + Lambda))."""
    c2 = np.clip(cos_t * cos_t, 1e-300, 1.0)
    return 0.5 * (np.sqrt(1.0 + alpha**2 * (1 - c2) / c2) - 1.0)


def schlick_g1(cos_t, alpha):
    """Schlick's approximation of a shadowing term, mu / (mu (1 - k) + k) with k = alpha^2
    (LuxCore's ``SchlickDistribution_SchlickG``, given its roughness alpha^2)."""
    k = alpha * alpha
    return cos_t / (cos_t * (1.0 - k) + k)


def ggx_g2(cos_o, cos_i, alpha, shadowing: str = "separable"):
    """Shadowing-masking: separable Smith G1(wo) G1(wi), height-correlated Smith
    1 / (1 + Lambda(wo) + Lambda(wi)) (Heitz 2014, eq. 99), or Schlick's separable
    approximation (:func:`schlick_g1`, LuxCore's metal2)."""
    if shadowing == "separable":
        return ggx_g1(cos_o, alpha) * ggx_g1(cos_i, alpha)
    if shadowing == "correlated":
        return 1.0 / (1.0 + ggx_lambda(cos_o, alpha) + ggx_lambda(cos_i, alpha))
    if shadowing == "schlick":
        return schlick_g1(cos_o, alpha) * schlick_g1(cos_i, alpha)
    raise ValueError(f"unknown shadowing {shadowing!r}")


def ggx_albedo(mu_o, alpha: float, n_theta: int = 256, n_phi: int = 256, shadowing: str = "separable"):
    """Directional albedo of GGX with F = 1 and Smith G2 (``shadowing``: separable or
    height-correlated, see :func:`ggx_g2`),
    A(mu_o) = int D(m) G2(wo, wi) |wo.m| / cos(theta_o) d omega_m over
    microfacet normals m whose mirrored direction wi lies above the surface
    (change of variables d omega_i = 4 |wo.m| d omega_m). Quadrature in the
    half-vector parametrisation tan(theta_m) = alpha * tan(u * pi/2), which
    follows the width of D, times Gauss-Legendre in phi."""
    mu_o = np.atleast_1d(np.asarray(mu_o, dtype=float))
    u, wu = gauss_legendre(n_theta, 0.0, 1.0)
    tan_m = alpha * np.tan(u * math.pi / 2)
    dtan = alpha * math.pi / 2 / np.cos(u * math.pi / 2) ** 2
    cos_m = 1 / np.sqrt(1 + tan_m**2)
    sin_m = tan_m * cos_m
    # d omega_m = sin(theta_m) d theta_m dphi; d theta_m = cos^2 dtan
    jac = sin_m * cos_m**2 * dtan
    phi, wp = gauss_legendre(n_phi, 0.0, 2 * math.pi)
    # the integrand depends on phi through cos(phi) alone, and the Gauss-Legendre nodes on
    # [0, 2 pi] pair up as phi and 2 pi - phi with equal weights: half of them, weighted twice
    half = n_phi // 2
    if n_phi % 2 == 0:
        phi, wp = phi[:half], 2.0 * wp[:half]
    # wo = (sin theta_o, 0, cos theta_o): wo . m = sin_m cos(phi) sin_o + cos_m mu_o
    sx = sin_m[:, None] * np.cos(phi)[None, :]
    cz = cos_m[:, None]
    cz2 = 2 * cz
    dj = (ggx_d(cos_m, alpha) * jac)[:, None]
    out = np.empty(len(mu_o))
    # Per mu_o the work is some twenty operations on the (n_theta, n_phi / 2) grid, done in place
    # in preallocated arrays (3x faster than one new array each, 2.2 s to 0.7 s for a 2209-entry
    # table); each is the IEEE operation of the formula it stands for, in the formula's order
    # (2 wom cz as wom (2 cz): doubling is exact). The albedos are the plain expressions' to the
    # last bit (tests/analytic_scenes/test_catalogue.py; every entry of the tables, when this
    # was written: 3 shadowings x 4 alphas x 2209 mu).
    wom, wi, g, tmp = (np.empty(sx.shape) for _ in range(4))
    ok, above = np.empty(sx.shape, bool), np.empty(sx.shape, bool)
    for k, mo in enumerate(mu_o):
        so = math.sqrt(max(0.0, 1 - mo * mo))
        np.multiply(sx, so, out=wom)                # wo . m = sin_m cos(phi) sin_o + cos_m mu_o
        wom += cz * mo
        np.multiply(wom, cz2, out=wi)               # wi_z = 2 (wo . m) cos_m - mu_o
        wi -= mo
        np.greater(wi, 0, out=ok)
        np.greater(wom, 0, out=above)
        ok &= above
        np.copyto(wi, 1.0, where=~ok)
        _ggx_g2_into(mo, wi, alpha, shadowing, g, tmp)
        np.multiply(dj, g, out=g)                   # D jac G2 (wo . m) / mu_o
        g *= wom
        g /= mo
        np.copyto(g, 0.0, where=~ok)
        out[k] = wu @ g @ wp
    return out


def _ggx_g2_into(cos_o, cos_i, alpha, shadowing, out, tmp):
    """:func:`ggx_g2` for a scalar cos_o and an array cos_i, written into ``out`` (``tmp``: work
    space of its shape), with the same operations in the same order as :func:`ggx_g1`,
    :func:`ggx_lambda` and :func:`schlick_g1` (so the same bits)."""
    if shadowing == "schlick":
        k = alpha * alpha
        np.multiply(cos_i, 1.0 - k, out=tmp)
        tmp += k
        np.divide(cos_i, tmp, out=out)
        out *= schlick_g1(cos_o, alpha)
        return out
    if shadowing not in ("separable", "correlated"):
        raise ValueError(f"unknown shadowing {shadowing!r}")
    np.multiply(cos_i, cos_i, out=tmp)              # c2, clipped; then alpha^2 (1 - c2) / c2
    np.clip(tmp, 1e-300, 1.0, out=tmp)
    np.subtract(1, tmp, out=out)
    np.multiply(alpha**2, out, out=out)
    np.divide(out, tmp, out=out)
    out += 1.0
    np.sqrt(out, out=out)
    if shadowing == "separable":                    # G1 = 2 / (1 + sqrt(...))
        out += 1.0
        np.divide(2.0, out, out=out)
        out *= ggx_g1(cos_o, alpha)
        return out
    out -= 1.0                                      # Lambda = (sqrt(...) - 1) / 2
    out *= 0.5
    out += 1.0 + ggx_lambda(cos_o, alpha)           # 1 / (1 + Lambda(wo) + Lambda(wi))
    np.divide(1.0, out, out=out)
    return out


GGX_KINDS = {"separable": "ggx", "correlated": "ggx-correlated", "schlick": "ggx-schlick"}
"""The albedo table's kind of a rough conductor, by its shadowing."""


@lru_cache(maxsize=32)
def albedo_table(kind: str, param: float, n: int = 2049) -> tuple[np.ndarray, np.ndarray]:
    """Tabulated directional albedo on a grid in mu_o = cos(theta_o) (0, 1]. A GGX table takes
    0.4-0.5 s, so it is kept on disk too (:func:`_table_file`): a run reads what an earlier one computed
    with the same code."""
    if kind not in ("phong", *GGX_KINDS.values()):
        raise ValueError(kind)
    # uniform in mu, and geometric towards grazing, where near-delta lobes (GGX alpha 1e-4:
    # A falls from 0.994 to 0.88 between mu = 1e-3 and 1e-4) change within one uniform step
    mu = np.unique(np.concatenate([np.linspace(0.0, 1.0, n)[1:], np.geomspace(1e-7, 1e-2, 161)]))
    if kind == "phong":
        return mu, phong_albedo(mu, param)
    path = _table_file(kind, param, n)
    a = _read_table(path, mu)
    if a is None:
        shadowing = {v: k for k, v in GGX_KINDS.items()}[kind]
        a = ggx_albedo(mu, param, shadowing=shadowing)
        _write_table(path, mu, a)
    return mu, a


TABLE_CACHE = "FURNACE_CACHE"
"""The environment variable naming the directory albedo tables are kept in ("off": none kept);
default ``$XDG_CACHE_HOME/furnace``, else ``~/.cache/furnace``."""


@lru_cache(maxsize=1)
def _code_key() -> str:
    """What a kept table depends on: this module's source, NumPy's version and the machine (its
    vector maths may round tan and cos differently)."""
    import platform
    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(f"{np.__version__}:{platform.machine()}".encode())
    return h.hexdigest()[:20]


def _table_file(kind: str, param: float, n: int) -> Path | None:
    where = os.environ.get(TABLE_CACHE)
    if where == "off":
        return None
    if not where:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        where = os.path.join(base, "furnace")
    return Path(where) / f"albedo-{kind}-{float(param).hex()}-{n}-{_code_key()}.npz"


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype="<f8").tobytes()).hexdigest()


def _read_table(path: Path | None, mu: np.ndarray) -> np.ndarray | None:
    """A kept table's albedos, or None where there is none or it is not this grid's, whole and unedited."""
    if path is None:
        return None
    try:
        with open(path, "rb") as fh, np.load(fh) as z:
            got_mu, a, sha = z["mu"], z["a"], str(z["sha"][()])
    except Exception:  # noqa: BLE001 - missing, truncated, not an npz: computed again
        return None
    if got_mu.shape != mu.shape or not np.array_equal(got_mu, mu) or a.shape != mu.shape or sha != _digest(a):
        return None
    return np.asarray(a, dtype=float)


def _write_table(path: Path | None, mu: np.ndarray, a: np.ndarray) -> None:
    """Keeps a table (a temporary file, then ``os.replace``: a reader sees a whole file or none); a
    directory that cannot be written keeps none, silently (the cache is only a cache)."""
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, mu=mu, a=a, sha=np.array(_digest(a)))
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    except OSError:
        pass


def lobe_albedo_kind(material) -> tuple[str, float]:
    """The ``albedo_table`` kind and parameter of a glossy material of the scene model."""
    if material.kind == "roughconductor":
        return GGX_KINDS[material.shadowing], float(material.alpha)
    if material.kind == "phong":
        return "phong", float(material.exponent)
    raise ValueError(f"no directional albedo table for {material.kind!r}")


def directional_albedo(kind: str, param: float, mu_o):
    mu, a = albedo_table(kind, float(param))
    return np.interp(mu_o, mu, a)
