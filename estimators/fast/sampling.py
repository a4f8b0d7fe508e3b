"""Random numbers and direction sampling of the fast kernel, rows (3, n).

Uniforms come from the bit generator's raw words (float32) or
``Generator.random`` (float64). In a float64 kernel, directions and points on
lights are sampled from float32 uniforms in float32 arithmetic (float64
sin/cos cost 10x float32's), cast once and made unit vectors in float64 to
first order; every density and weight downstream is float64 and computed from
the float64 vector.
"""
from __future__ import annotations

import numpy as np

from .. import sampling as S
from .rows import dot

__all__ = ["Sampler"]


class Sampler:
    """The kernel's samplers for dtype ``dt`` (np.float32 or np.float64)."""

    def __init__(self, dt, force_u=None):
        self.dt = dt
        self.force_u = force_u      # EstimatorConfig.force_u: ends of [0, 1) forced (stress test)

    def uniform(self, rng, rows, n, single=False):
        """(rows, n) uniforms in [0, 1): in float32 from raw 32-bit words of the bit generator
        (resolution 2^-23), in float64 from ``Generator.random`` (2^-53). ``single``: float32
        whatever the kernel's dtype (the inputs of direction and light-point sampling)."""
        if self.dt is np.float32 or single:
            w = rng.bit_generator.random_raw((rows * n + 1) // 2).view(np.uint32)[: rows * n]
            # 23 random mantissa bits under the exponent of 1.0: a float in [1, 2), minus 1
            w >>= np.uint32(9)
            w |= np.uint32(0x3F800000)
            u = w.view(np.float32)
            u -= np.float32(1.0)
            u = u.reshape(rows, n)
        else:
            u = rng.random((rows, n))
        return u if self.force_u is None else S.force_ends(u, self.force_u, rng)

    def cos_sin(self, u):
        """cos and sin of 2 pi u. In float64 they are evaluated in float32 (10x cheaper) and
        renormalised to the unit circle to first order, 1/sqrt(1+e) ~ 1 - e/2 (|e| < 1e-6,
        so the error left is ~1e-13): directions stay unit vectors in float64."""
        if self.dt is np.float32:
            phi = u * np.float32(S.TWO_PI)
            return np.cos(phi), np.sin(phi)
        phi = (u * S.TWO_PI).astype(np.float32)
        cs = np.empty((2, len(phi)), np.float32)
        np.cos(phi, out=cs[0])
        np.sin(phi, out=cs[1])
        cs = cs.astype(np.float64)
        cs *= renorm(cs)
        return cs[0], cs[1]

    def unit_sphere(self, u1, u2, out=None, unit=True):
        """Uniform directions on the unit sphere, (3, n), from float32 uniforms u1, u2 (z = 1 - 2 u1,
        azimuth 2 pi u2), computed in float32: z exactly, the radius of its circle as
        2 sqrt(u1 (1 - u1)) (accurate near the poles, where 1 - z^2 would cancel). In float64 the
        vectors are cast and, if ``unit``, renormalised to first order (1/sqrt(1 + e) ~ 1 - e/2,
        |e| < 1e-6: unit to ~1e-13); without ``unit`` they are unit only to float32 precision,
        for a caller that normalises anyway. Float32 sampling is 2.5x cheaper than float64
        (float64 sin/cos alone cost 10x float32's); every density and weight downstream is
        computed in float64 from the float64 vector."""
        f = np.float32
        n = len(u1)
        single = self.dt is np.float32
        if out is None:
            out = np.empty((3, n), self.dt)
        s = out if single else np.empty((3, n), f)    # float32 work rows, cast once at the end
        r = np.subtract(f(1.0), u1)
        r *= u1
        np.sqrt(r, out=r)
        r += r
        np.multiply(u2, f(S.TWO_PI), out=s[1])
        np.cos(s[1], out=s[0])
        np.sin(s[1], out=s[1])
        s[0] *= r
        s[1] *= r
        np.multiply(u1, f(-2.0), out=s[2])    # exact (u1 is a multiple of 2^-23)
        s[2] += f(1.0)
        if not single:
            out[...] = s
            if unit:
                out *= renorm(out)
        return out

    def cosine_direction(self, u1, u2, ng, out=None):
        """Cosine-distributed unit directions about the unit normals ng (3, n) from float32 uniforms:
        normalize(ng + s), s uniform on the unit sphere; returns (directions, their cosines to ng,
        whether each is defined: s = -ng has no direction, probability ~2^-46). For unit s,
        |s + n|^2 = 2 + 2 s.n, so the cosine is |s + n| / 2: free in float32; in float64 s is
        unit only to float32 precision, so the cosine is taken from the float64 direction."""
        s = self.unit_sphere(u1, u2, out=out, unit=False)
        s += ng
        nrm = dot(s, s, np.empty(s.shape[1], self.dt))
        np.sqrt(nrm, out=nrm)
        good = nrm > 0
        single = self.dt is np.float32
        cos = nrm * 0.5 if single else None
        np.maximum(nrm, 1e-30, out=nrm)
        s *= np.reciprocal(nrm, out=nrm)
        if not single:
            cos = dot(s, ng, nrm)
        return s, cos, good


def renorm(s):
    """1 / |s| to first order, 1.5 - |s|^2 / 2, for float64 vectors s (rows, n) unit to float32
    precision (|s|^2 = 1 + e, |e| < 1e-6: the factor is right to ~1e-13)."""
    k = dot(s, s, np.empty(s.shape[1]))
    k *= -0.5
    k += 1.5
    return k
