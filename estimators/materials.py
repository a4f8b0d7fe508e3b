"""Material components with ``eval`` / ``sample`` / ``pdf`` in the local
shading frame (z along the shading normal, already turned towards wo for
opaque materials). ``eval`` returns fr (RGB); ``sample`` returns the direction,
the weight fr cos / pdf, the pdf per steradian and whether the lobe is a delta.
A Mixture is flattened into weighted components; the tracer picks one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import sampling as S


@dataclass(frozen=True)
class Component:
    kind: str                 # lambertian | phong | ggx | ggx-correlated | ggx-schlick | mirror | dielectric
    rgb: tuple                # albedo / ks / reflectance (1,1,1 for dielectric)
    param: float = 0.0        # phong exponent, ggx alpha, dielectric ior
    weight: float = 1.0       # selection probability within the material

    @property
    def delta(self) -> bool:
        return self.kind in ("mirror", "dielectric")

    @property
    def albedo_bound(self) -> float:
        """An upper bound of the directional albedo, used by the albedo RR rule."""
        return 1.0 if self.kind == "dielectric" else float(max(self.rgb))


def flatten(material) -> tuple[Component, ...]:
    k = material.kind
    if k == "black":
        return ()
    if k == "mixture":
        out = []
        for c, w in zip(material.components, material.weights):
            for sub in flatten(c):
                out.append(Component(sub.kind, sub.rgb, sub.param, sub.weight * w))
        return tuple(x for x in out if x.weight > 0)
    if k == "lambertian":
        return (Component("lambertian", material.albedo),)
    if k == "phong":
        return (Component("phong", material.ks, material.exponent),)
    if k == "roughconductor":
        return (Component(GGX_KINDS[material.shadowing], material.reflectance, material.alpha),)
    if k == "mirror":
        return (Component("mirror", material.reflectance),)
    if k == "dielectric":
        return (Component("dielectric", (1.0, 1.0, 1.0), material.ior),)
    raise ValueError(f"unknown material kind {k!r}")


def _reflect_z(w):
    return np.stack([-w[..., 0], -w[..., 1], w[..., 2]], axis=-1)


# ------------------------------------------------------------------ eval
GGX_KINDS = {"separable": "ggx", "correlated": "ggx-correlated", "schlick": "ggx-schlick"}
GGX = tuple(GGX_KINDS.values())


def _schlick_g1(cos_t, alpha):
    """Schlick's shadowing term mu / (mu (1 - alpha^2) + alpha^2) (LuxCore's metal2)."""
    k = alpha * alpha
    return cos_t / (cos_t * (1.0 - k) + k)


def _ggx_g2(kind, g1o, g1i):
    """Smith G2 from the two G1 = 1 / (1 + Lambda): separable G1o G1i, or height-correlated
    1 / (1 + Lambda_o + Lambda_i) = 1 / (1 / G1o + 1 / G1i - 1); for ``ggx-schlick`` the two
    arguments are Schlick's G1s and G2 is their product."""
    if kind in ("ggx", "ggx-schlick"):
        return g1o * g1i
    with np.errstate(divide="ignore"):          # (a G1 of 0, below the horizon, gives G2 = 0)
        return 1.0 / (1.0 / g1o + 1.0 / g1i - 1.0)


def eval_fr(c: Component, wo, wi):
    """fr(wo, wi) for a non-delta component, RGB; zero unless both above the horizon."""
    rgb = np.asarray(c.rgb)
    ok = (wo[..., 2] > 0) & (wi[..., 2] > 0)
    if c.kind == "lambertian":
        return np.where(ok[..., None], rgb * S.INV_PI, 0.0)
    if c.kind == "phong":
        r = _reflect_z(wo)
        ca = np.maximum(np.einsum("...i,...i->...", wi, r), 0.0)
        v = (c.param + 2.0) * S.INV_TWO_PI * ca**c.param
        return np.where(ok, v, 0.0)[..., None] * rgb
    if c.kind in GGX:
        h = wo + wi
        h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
        a = c.param
        d = S.ggx_d(h[..., 2], a)
        g1 = _schlick_g1 if c.kind == "ggx-schlick" else S.ggx_g1
        g = _ggx_g2(c.kind, g1(wo[..., 2], a), g1(wi[..., 2], a))
        v = d * g / np.maximum(4.0 * wo[..., 2] * wi[..., 2], 1e-300)
        return np.where(ok, v, 0.0)[..., None] * rgb
    raise ValueError(f"eval of delta component {c.kind}")


def pdf_sa(c: Component, wo, wi, mode: str):
    """Solid-angle density with which ``sample`` (mode 'brdf') or uniform
    hemisphere sampling (mode 'uniform') produces wi."""
    if mode == "uniform":
        return S.pdf_uniform_hemisphere_sa(wi[..., 2]) * (wo[..., 2] > 0)
    ok = (wo[..., 2] > 0) & (wi[..., 2] > 0)
    if c.kind == "lambertian":
        return np.where(ok, S.pdf_cosine_hemisphere_sa(wi[..., 2]), 0.0)
    if c.kind == "phong":
        ca = np.einsum("...i,...i->...", wi, _reflect_z(wo))
        return np.where(ok, S.pdf_phong_lobe_sa(ca, c.param), 0.0)
    if c.kind in GGX:
        h = wo + wi
        h = h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-300)
        woh = np.einsum("...i,...i->...", wo, h)
        p = S.pdf_ggx_visible_normal_sa(wo, h, c.param) / np.maximum(4.0 * woh, 1e-300)
        return np.where(ok & (woh > 0), p, 0.0)
    raise ValueError(f"pdf of delta component {c.kind}")


# ---------------------------------------------------------------- sample
def sample(c: Component, wo, u1, u2, mode: str):
    """Returns (wi, weight RGB = fr cos / pdf, pdf per sr, delta flag array)."""
    n = wo.shape[0]
    rgb = np.asarray(c.rgb)
    if c.delta:
        if c.kind == "mirror":
            wi = _reflect_z(wo)
            return wi, np.broadcast_to(rgb, (n, 3)).copy(), np.full(n, np.inf), np.ones(n, bool)
        return _sample_dielectric(c, wo, u1)
    if mode == "uniform":
        wi = S.sample_uniform_hemisphere(u1, u2)
        pdf = S.pdf_uniform_hemisphere_sa(wi[..., 2])
        # u1 = 0 gives z = 0, on the horizon, where the pdf is 0 and so is cos: weight 0, not 0 / 0
        ratio = np.divide(wi[..., 2], pdf, out=np.zeros(n, np.result_type(wi, pdf)), where=pdf > 0)
        weight = eval_fr(c, wo, wi) * ratio[..., None]
        return wi, weight, pdf, np.zeros(n, bool)
    if c.kind == "lambertian":
        wi = S.sample_cosine_hemisphere(u1, u2)
        pdf = S.pdf_cosine_hemisphere_sa(wi[..., 2])
        return wi, np.broadcast_to(rgb, (n, 3)).copy(), pdf, np.zeros(n, bool)
    if c.kind == "phong":
        r = _reflect_z(wo)
        t, b = S.frame_from_normal(r)
        local = S.sample_phong_lobe(u1, u2, c.param)
        wi = S.to_world(local, t, b, r)
        pdf = S.pdf_phong_lobe_sa(local[..., 2], c.param)
        up = wi[..., 2] > 0
        w = np.where(up, (c.param + 2.0) / (c.param + 1.0) * wi[..., 2], 0.0)
        return wi, w[..., None] * rgb, pdf, np.zeros(n, bool)
    if c.kind in GGX:
        m = S.sample_ggx_visible_normal(wo, u1, u2, c.param)
        wom = np.einsum("...i,...i->...", wo, m)
        wi = 2.0 * wom[..., None] * m - wo
        pdf = S.pdf_ggx_visible_normal_sa(wo, m, c.param) / np.maximum(4.0 * wom, 1e-300)
        # fr cos / pdf = G2 / G1(wo) under visible-normal sampling: G1(wi) when separable
        g = S.ggx_g1(wi[..., 2], c.param)
        if c.kind == "ggx-correlated":
            g1o = S.ggx_g1(wo[..., 2], c.param)
            g = _ggx_g2(c.kind, g1o, g) / g1o
        elif c.kind == "ggx-schlick":        # Schlick's G2 over the Smith G1(wo) the visible normals carry
            g = _schlick_g1(wo[..., 2], c.param) * _schlick_g1(wi[..., 2], c.param) / S.ggx_g1(wo[..., 2], c.param)
        w = np.where(wi[..., 2] > 0, g, 0.0)
        return wi, w[..., None] * rgb, pdf, np.zeros(n, bool)
    raise ValueError(c.kind)


def fresnel_dielectric(cos_i, eta):
    """Unpolarised Fresnel reflectance; cos_i > 0 on the incident side, eta =
    n_t / n_i. Returns (F, cos_t) with F = 1 under total internal reflection."""
    sin2_t = (1.0 - cos_i * cos_i) / (eta * eta)
    tir = sin2_t >= 1.0
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin2_t))
    with np.errstate(divide="ignore", invalid="ignore"):
        rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
        rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
        f = 0.5 * (rs * rs + rp * rp)
    # total internal reflection, and grazing incidence (cos_i = 0, the limit F -> 1)
    f = np.where(tir | (cos_i <= 0) | ~np.isfinite(f), 1.0, f)
    return f, cos_t


def _sample_dielectric(c: Component, wo, u1):
    """wo in a frame whose z is the *geometric* normal (not flipped); the side
    of wo decides entering (z > 0: eta = ior) or leaving (eta = 1/ior).
    Reflection with probability F (weight 1), refraction otherwise with radiance
    weight (n_o / n_t)^2 = 1 / eta^2."""
    n = wo.shape[0]
    cos_o = wo[..., 2]
    entering = cos_o > 0
    eta = np.where(entering, c.param, 1.0 / c.param)
    ci = np.abs(cos_o)
    f, cos_t = fresnel_dielectric(ci, eta)
    refl = u1 < f
    wi_r = _reflect_z(wo)
    sgn = np.where(entering, -1.0, 1.0)
    wi_t = np.stack([-wo[..., 0] / eta, -wo[..., 1] / eta, sgn * cos_t], axis=-1)
    wi = np.where(refl[..., None], wi_r, wi_t)
    w = np.where(refl, 1.0, 1.0 / (eta * eta))
    return wi, np.repeat(w[:, None], 3, axis=1), np.full(n, np.inf), np.ones(n, bool)
