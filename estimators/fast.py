"""A struct-of-arrays kernel for diffuse scenes lit by area lights.

The general loop in :mod:`estimators.tracer` handles every material and light
through arrays of shape ``(n, 3)``, masks and gathers; it costs about a
microsecond per path vertex. This kernel handles one scene class -- every
surface Lambertian or black, every light an area light (sphere, rectangle,
disk), no environment, no point light -- and runs every estimator option of
:class:`~estimators.config.EstimatorConfig` (and the ``broken:`` faults that
apply) on it at 40-100 ns per vertex. How (each step measured, after
``shared/PERFORMANCE.md``):

* structure of arrays: the path state is one ``(8 + 2 nc, n)`` block of rows
  (origin, direction, throughput, radiance, pdf, depth), every arithmetic step
  an in-place ufunc or an ``einsum`` dot product over contiguous rows;
* paths enter a pool of ``cfg.chunk`` as others end; a path that ends has its
  radiance written out at once and is compacted away lazily, when more than
  1/8 of the pool is dead (compaction copies the whole state);
* no shading frames: a cosine-distributed direction about n is
  ``normalize(n + s)`` with s uniform on the unit sphere (its cosine is
  ``|n + s| / 2``), a uniform one is s turned into n's hemisphere;
* float32 throughout on request. In float64 the samples of directions and of
  points on lights are drawn in float32 (float32 uniforms, float32 sin/cos:
  2.5x cheaper) and made unit vectors in float64; every density, weight, hit
  and sum is float64 and computed from the float64 vector, so the estimator is
  consistent to float64 rounding, and only the sampled distribution is
  resolved to ~1e-7 (the uniforms' 2^-23 steps). Decisions (roulette, light
  pick) use float64 uniforms. Random numbers come from SFC64, float32 ones as
  raw 32-bit words under the exponent of 1.0;
* what the scene does not need is not computed: no shadow rays where
  visibility is certain and none against shapes that cannot block (the light
  itself, the flat surface the points lie on); no light selection with one
  light; the enclosure's intersection as its far root (from a path vertex,
  which lies on it, the chord -2 (o - c).d), its cosine from the ray
  parameter, and (float64) light sampling's geometry from two dot products; with grey albedos and one light colour (``nc = 1``),
  throughput and radiance are one row each and the colour is applied to the
  per-pixel sums at the end.

It draws random numbers in its own order, so its images differ from the
general loop's sample by sample; they agree in distribution, which
``tests/test_fast_kernel.py`` checks (one- and two-sample tests against the
closed forms and the general loop, and the deliberate faults caught here too).
"""
from __future__ import annotations

import math

import numpy as np

from .compiled import Compiled, light_selection
from .config import EstimatorConfig
from .tracer import HARD_MAX_DEPTH, cone_sampled
from . import sampling as S

__all__ = ["FastTracer", "ineligible"]

_FAULTS = (None, "no-rr-division", "no-cos", "light-pdf-x2", "mis-ignores-pick", "cosine-as-uniform",
           "no-env-weight")   # the last has nothing to act on without an environment


def ineligible(C: Compiled, cfg: EstimatorConfig) -> str | None:
    """Why this kernel cannot render (C, cfg), or None if it can."""
    if cfg.fault not in _FAULTS:
        return f"fault {cfg.fault!r} is only implemented in the general loop"
    if C.env is not None:
        return "the scene has an environment light"
    for lt in C.lights:
        if lt.kind not in ("sphere", "rectangle", "disk"):
            return f"the scene has a {lt.kind} light (the kernel handles area lights only)"
    for comps in C.obj_material:
        if comps and (len(comps) != 1 or comps[0].kind != "lambertian" or comps[0].weight != 1.0):
            return "a material is not plain Lambertian or black"
    return None


def _lin(x, a):
    """sum_i a[i] x[i] for rows x (3, n) and constants a (3,), skipping zero coefficients
    (axis-aligned planes need one product, not three)."""
    terms = [i for i in range(3) if a[i] != 0]
    if not terms:
        return np.zeros(x.shape[1], x.dtype)
    out = x[terms[0]] * a[terms[0]]
    for i in terms[1:]:
        out += x[i] * a[i]
    return out


def _dot(a, b, out):
    """out = a . b for (3, n) row blocks (either may be one column (3, 1)); ``einsum`` is one
    pass, twice as fast as five ufunc calls."""
    if a.shape[1] == 1 and b.shape[1] == 1:
        out[...] = a[:, 0] @ b[:, 0]
        return out
    if a.shape[1] == 1:
        return np.matmul(a[:, 0], b, out=out)
    if b.shape[1] == 1:
        return np.matmul(b[:, 0], a, out=out)
    return np.einsum("ij,ij->j", a, b, out=out)


class FastTracer:
    """Renders a compiled diffuse / area-light scene with one estimator configuration."""

    def __init__(self, C: Compiled, cfg: EstimatorConfig):
        why = ineligible(C, cfg)
        if why:
            raise ValueError(f"the fast kernel cannot render this scene: {why}")
        self.C, self.cfg = C, cfg
        dt = self.dt = np.float32 if cfg.dtype == "float32" else np.float64
        self.eps = (1e-7 if cfg.dtype == "float64" else 5e-4) * C.scale
        self.shrink = 1.0 - (1e-6 if cfg.dtype == "float64" else 1e-3)
        self.truncated = 0
        n_obj = len(C.obj_material)
        self.albedo = np.zeros((n_obj, 3))
        for k, comps in enumerate(C.obj_material):
            if comps:
                self.albedo[k] = comps[0].rgb
        self.black = ~np.any(self.albedo > 0, axis=1)
        self.emit = C.obj_emit.copy()
        # colour factorisation: with grey albedos and every light the same colour, the
        # radiance of every path is a scalar times that colour, so throughput and
        # radiance are one row each instead of three (the colour is applied at the end)
        self.colour = None
        grey = np.all(self.albedo == self.albedo[:, :1], axis=1)
        lit = C.obj_light >= 0
        if C.specialised and grey.all() and lit.any() and self.emit[lit][0].max() > 0:
            col = self.emit[lit][0]
            k = self.emit[:, np.argmax(col)] / col.max()
            if np.all(self.emit == k[:, None] * col[None, :]):
                self.colour = col
                self.albedo, self.emit = self.albedo[:, :1], k[:, None]
        self.nc = 1 if self.colour is not None else 3
        self.emit = self.emit.astype(dt)
        # per object: albedo as a (nc, 1) column, its largest channel (the weight rule's q and
        # the throughput bound) and the albedo rule's q; looked up every bounce
        self.alb_col = [self.albedo[k].astype(dt)[:, None] for k in range(n_obj)]
        self.amax = self.albedo.max(axis=1).astype(dt)
        self.alb_q = np.minimum(self.albedo.max(axis=1), 1.0)
        # shapes for intersection: (kind, object, constants...)
        self.shapes = []
        for k in range(len(C.sph_r)):
            c = C.sph_c[k]
            self.shapes.append(("sphere", int(C.sph_obj[k]), c.astype(dt)[:, None], float(C.sph_r[k]) ** 2,
                                not np.any(c), float(C.sph_r[k]), bool(C.sph_in[k])))
        # (constants are stored in the kernel's dtype: a NumPy float64 scalar times a float32
        # array would silently give float64)
        for k in range(len(C.rect_obj)):
            c, nk, a0, a1 = C.rect_c[k], C.rect_n[k], C.rect_a0[k], C.rect_a1[k]
            self.shapes.append(("rect", int(C.rect_obj[k]), nk.astype(dt), float(nk @ c), a0.astype(dt),
                                float(a0 @ c), a1.astype(dt), float(a1 @ c)))
        for k in range(len(C.disk_obj)):
            c, nk = C.disk_c[k], C.disk_n[k]
            self.shapes.append(("disk", int(C.disk_obj[k]), nk.astype(dt), float(nk @ c), c.astype(dt),
                                float(C.disk_r[k]) ** 2))
        self._occluder_cache = {}
        # lights
        self.pmf, self.select = light_selection(C, cfg.light_pick)
        self.obj_light = C.obj_light
        self.light_data = [{k: (v.astype(dt) if isinstance(v, np.ndarray) else v) for k, v in self._light_data(lt).items()}
                           for lt in C.lights]
        self.any_cone = any(Ld.get("cone") for Ld in self.light_data)
        # the camera inside one inward sphere, nothing else: every ray's hit
        # is that sphere's far root, and no shadow ray can be blocked
        self.enclosure = bool(C.visibility_certain and n_obj == 1 and self.shapes[0][0] == "sphere")
        self.n_obj = n_obj

    def _light_data(self, lt):
        C = self.C
        if lt.kind == "sphere":
            k = int(np.nonzero(C.sph_obj == lt.obj)[0][0])
            r = float(C.sph_r[k])
            return dict(kind="sphere", c=C.sph_c[k], r=r, inward=bool(C.sph_in[k]), area=4 * math.pi * r * r,
                        off_origin=bool(np.any(C.sph_c[k])),
                        cone=self.cfg.sphere_sampling == "solid_angle" and not C.sph_in[k])
        if lt.kind == "rectangle":
            k = int(np.nonzero(C.rect_obj == lt.obj)[0][0])
            return dict(kind="rectangle", c=C.rect_c[k], e0=C.rect_e0[k], e1=C.rect_e1[k], n=C.rect_n[k],
                        area=float(np.linalg.norm(np.cross(C.rect_e0[k], C.rect_e1[k]))))
        k = int(np.nonzero(C.disk_obj == lt.obj)[0][0])
        t, b = S.frame_from_normal(C.disk_n[k][None, :])
        return dict(kind="disk", c=C.disk_c[k], n=C.disk_n[k], r=float(C.disk_r[k]), t=t[0], b=b[0],
                    area=math.pi * float(C.disk_r[k]) ** 2)

    # ------------------------------------------------------------ random numbers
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
            return u.reshape(rows, n)
        return rng.random((rows, n))

    def _cos_sin(self, u):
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
        cs *= self._renorm(cs)
        return cs[0], cs[1]

    def _unit_sphere(self, u1, u2, out=None, unit=True):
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
                out *= self._renorm(out)
        return out

    def _cosine_direction(self, u1, u2, ng, out=None):
        """Cosine-distributed unit directions about the unit normals ng (3, n) from float32 uniforms:
        normalize(ng + s), s uniform on the unit sphere; returns (directions, their cosines to ng,
        whether each is defined: s = -ng has no direction, probability ~2^-46). For unit s,
        |s + n|^2 = 2 + 2 s.n, so the cosine is |s + n| / 2: free in float32; in float64 s is
        unit only to float32 precision, so the cosine is taken from the float64 direction."""
        s = self._unit_sphere(u1, u2, out=out, unit=False)
        s += ng
        nrm = _dot(s, s, np.empty(s.shape[1], self.dt))
        np.sqrt(nrm, out=nrm)
        good = nrm > 0
        single = self.dt is np.float32
        cos = nrm * 0.5 if single else None
        np.maximum(nrm, 1e-30, out=nrm)
        s *= np.reciprocal(nrm, out=nrm)
        if not single:
            cos = _dot(s, ng, nrm)
        return s, cos, good

    @staticmethod
    def _renorm(s):
        """1 / |s| to first order, 1.5 - |s|^2 / 2, for float64 vectors s (rows, n) unit to float32
        precision (|s|^2 = 1 + e, |e| < 1e-6: the factor is right to ~1e-13)."""
        k = _dot(s, s, np.empty(s.shape[1]))
        k *= -0.5
        k += 1.5
        return k

    # ------------------------------------------------------------ geometry
    def intersect(self, o, d, t_eps, skip=None, on_enclosure=False):
        """Closest hit with t > t_eps: (t, object index or -1); the enclosure gives (t, None).
        ``o`` may be one origin (3, 1) for all rays. ``skip``: a flat object every ray
        starts on (it cannot hit it again). ``on_enclosure``: every origin is a point of the
        enclosure (a path vertex, not the camera), so the hit is the chord's other end."""
        n = d.shape[1]
        dt = self.dt
        if self.enclosure:
            c, r2, at0 = self.shapes[0][2:5]
            oc = o if at0 else o - c
            b = _dot(oc, d, np.empty(n, dt))
            self._b = b                    # (o - c).d, from which the hit's cosine follows
            if on_enclosure:
                # |o - c| = R: the roots are 0 and -2 (o - c).d (the quadratic's constant
                # term |o - c|^2 - R^2 is zero up to rounding, so it is not computed)
                return b * -2.0, None
            cc = _dot(oc, oc, np.empty(n, dt))
            cc -= r2
            disc = np.multiply(b, b)
            disc -= cc
            np.maximum(disc, 0.0, out=disc)
            np.sqrt(disc, out=disc)
            disc -= b                      # far root: every origin is inside or on the sphere
            return disc, None
        t = np.full(n, np.inf, dt)
        obj = np.full(n, -1, np.int16)
        for sh in self.shapes:
            if sh[1] == skip and sh[0] != "sphere":
                continue
            tk, ok = self._candidate(sh, o, d, t_eps)
            ok &= tk < t
            np.copyto(t, tk, where=ok)
            obj[ok] = sh[1]
        return t, obj

    def _candidate(self, sh, o, d, t_eps, tmax=None):
        """Ray parameter of the hit with one shape and whether it is one (t_eps < t < tmax)."""
        n = d.shape[1]
        kind = sh[0]
        if kind == "sphere":
            c, r2, at0 = sh[2:5]
            oc = o if at0 else o - c
            b = _dot(oc, d, np.empty(n, self.dt))
            if oc.shape[1] == 1:
                cc = float(oc[:, 0] @ oc[:, 0]) - r2
            else:
                cc = _dot(oc, oc, np.empty(n, self.dt))
                cc -= r2
            disc = np.multiply(b, b)
            disc -= cc
            ok = disc >= 0
            np.maximum(disc, 0.0, out=disc)
            np.sqrt(disc, out=disc)
            np.negative(b, out=b)
            tk = b - disc                 # near root, or the far one where the near is behind
            # from outside (cc > 0) the roots have the same sign: the far one is never needed
            if not (np.ndim(cc) == 0 and cc > 0):
                far = tk <= t_eps
                if far.any():
                    disc += disc
                    disc *= far
                    tk += disc
            ok &= tk > t_eps
        else:
            nk, nc = sh[2], sh[3]
            num = nc - _lin(o, nk)        # one number when all rays share an origin
            tk = _lin(d, nk)
            np.divide(num, tk, out=tk)
            ok = tk > t_eps
        if tmax is not None:
            ok &= tk < tmax
        if kind == "rect":
            for a, ca in ((sh[4], sh[5]), (sh[6], sh[7])):
                s = _lin(d, a)                # (o + t d - c) . a = o.a - c.a + t d.a
                s *= tk
                oa = _lin(o, a)
                if oa.size == 1:
                    s += float(oa[0]) - ca
                else:
                    oa -= ca
                    s += oa
                ok &= s >= 0
                ok &= s <= 1
        elif kind == "disk":
            q = d * tk
            q += o
            q -= sh[4][:, None]
            s = _dot(q, q, np.empty(n, self.dt))
            ok &= s <= sh[5]
        return tk, ok

    def normals(self, obj, p, k0):
        """Geometric normals (3, n) at hit points p of objects obj (None: every path hit object k0)."""
        n = np.empty_like(p)
        for sh in self.shapes:
            k = sh[1]
            if obj is not None:
                sel = np.flatnonzero(obj == k)
                if sel.size == 0:
                    continue
            elif k != k0:
                continue
            if sh[0] == "sphere":
                c, at0, r, inward = sh[2], sh[4], sh[5], sh[6]
                s = -1.0 / r if inward else 1.0 / r
                if obj is None:
                    np.multiply(p if at0 else p - c, s, out=n)
                else:
                    n[:, sel] = (p[:, sel] - c) * s
            else:
                nk = sh[2]
                if obj is None:
                    n[:] = nk[:, None]
                else:
                    for i in range(3):
                        n[i][sel] = nk[i]
        return n

    def occluders(self, li, k0):
        """Shapes that can block a shadow ray to light li from points on object k0 (None: any).
        Not the light itself (convex, and only front-facing points are connected), nor
        a flat surface the shading points all lie on."""
        key = (li, k0)
        if key not in self._occluder_cache:
            own = self.C.lights[li].obj
            self._occluder_cache[key] = [sh for sh in self.shapes
                                         if sh[1] != own and not (sh[1] == k0 and sh[0] != "sphere")]
        return self._occluder_cache[key]

    def occluded(self, o, y, shapes):
        """Whether the segment from o to light point y (both (3, n)) is blocked by one of ``shapes``."""
        v = y - o
        dist = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        v /= dist
        dist *= self.shrink
        blocked = np.zeros(o.shape[1], bool)
        for sh in shapes:
            blocked |= self._candidate(sh, o, v, 0.0, dist)[1]
        return blocked

    # ------------------------------------------------------------ lights
    def light_pdf_at_hit(self, li, o, t, cos_y):
        """p_l per steradian, times the pick probability, with which light sampling at o
        would have chosen the hit at distance t (|cos| cos_y at the light)."""
        Ld = self.light_data[li]
        pick = float(self.pmf[li]) if self.cfg.fault != "mis-ignores-pick" else 1.0   # Python float: a
        # NumPy float64 scalar would run the in-place product below in float64 for float32 arrays
        pa = t * t
        pa *= pick / Ld["area"]
        pa /= cos_y
        if Ld.get("cone"):
            c = Ld["c"]
            dc2 = (o[0] - c[0]) ** 2 + (o[1] - c[1]) ** 2 + (o[2] - c[2]) ** 2
            out = cone_sampled(dc2, Ld["r"], Ld["inward"], self.cfg)     # the one predicate sampling uses
            if out.any():
                cos_max = np.sqrt(np.maximum(0.0, 1.0 - Ld["r"] ** 2 / np.where(out, dc2, 1.0)))
                p_cone = pick / (S.TWO_PI * np.maximum(1.0 - cos_max, 1e-300))
                pa = np.where(out, p_cone, pa).astype(self.dt)
        return pa

    def sample_light(self, Ld, p, u1, u2):
        """A point y (3, n) on light Ld seen from p, the unit direction wi to it, and 1 / p_l
        (p_l per steradian, without the pick probability; 0 where y sends nothing to p)."""
        if Ld["kind"] == "sphere" and Ld["cone"]:
            return self._sample_sphere_cone(Ld, p, u1, u2)
        return self._sample_area(Ld, p, u1, u2)

    def _sample_area(self, Ld, p, u1, u2):
        """``sample_light`` by area: 1 / p_l = max(cos_y, 0) A / d^2."""
        y, wi, cos_y = self._area_point(Ld, p, u1, u2)
        n = p.shape[1]
        d2 = _dot(wi, wi, np.empty(n, self.dt))
        inv = np.sqrt(d2)
        np.reciprocal(inv, out=inv)
        wi *= inv
        cos_y *= inv
        np.maximum(cos_y, 0.0, out=cos_y)
        cos_y *= Ld["area"]
        cos_y /= d2
        return y, wi, cos_y

    def _area_point(self, Ld, p, u1, u2):
        """A point y uniform on the area of light Ld, v = y - p and cos_y |v| (signed: > 0
        where y faces p), for the kinds sampled by area."""
        dt = self.dt
        n = p.shape[1]
        if Ld["kind"] == "sphere":
            s = self._unit_sphere(u1, u2, unit=False)      # the outward normal at y, times 1/k
            # in float64 the renormalisation k enters y's radius and cos_y, not s itself
            k = self._renorm(s) if dt is np.float64 else None
            if k is None:
                # (a copy when r = 1: y is moved off the origin below, s must stay the normal)
                y = s * Ld["r"] if Ld["r"] != 1.0 else (s.copy() if Ld["off_origin"] else s)
            else:
                y = s * (k * Ld["r"] if Ld["r"] != 1.0 else k)
            if Ld["off_origin"]:
                y += Ld["c"][:, None]
            v = y - p
            cyd = _dot(s, v, np.empty(n, dt))
            if k is not None:
                cyd *= k
            if not Ld["inward"]:
                np.negative(cyd, out=cyd)
            return y, v, cyd
        y = np.empty((3, n), dt)
        if Ld["kind"] == "rectangle":
            for i in range(3):
                np.multiply(u1, Ld["e0"][i], out=y[i])
                y[i] += u2 * Ld["e1"][i]
                y[i] += Ld["c"][i]
        else:
            rr = np.sqrt(u1, dtype=dt)            # (u1 may be float32 in a float64 kernel)
            rr *= Ld["r"]
            c, s = self._cos_sin(u2)
            c *= rr
            s *= rr
            for i in range(3):
                np.multiply(c, Ld["t"][i], out=y[i])
                y[i] += s * Ld["b"][i]
                y[i] += Ld["c"][i]
        v = y - p
        cyd = _lin(v, -Ld["n"])
        return y, v, cyd

    def _area_terms(self, Ld, p, n, u1, u2):
        """For a point y sampled by area on light Ld from points p with normals n: y (None where
        no shadow ray will need it), n.v, cos_y |v| (signed as in ``_area_point``) and 1 / |v|^2,
        v = y - p.

        In the float64 enclosure the light is the enclosing sphere (centre c, radius R) and n is
        -(p - c) / R (``normals``), so with q = p - c and w = s.q for the unit normal s at y:
        cos_y |v| = R - w, n.v = |q|^2 / R - w, |v|^2 = R^2 + |q|^2 - 2 R w -- two dot products
        instead of forming y and v (float64 A: +6.5%; float32 gains nothing). The forms cancel
        where y nears p (relative error ~ eps R^2 / |v|^2: 1e-10 at |v| = 1e-3 R, a point
        that close has probability 2.5e-7); the general path forms v."""
        if self.enclosure and self.dt is np.float64:
            R = Ld["r"]
            s = self._unit_sphere(u1, u2, unit=False)
            m = s.shape[1]
            q = p - Ld["c"][:, None] if Ld["off_origin"] else p
            w = _dot(s, q, np.empty(m))
            w *= self._renorm(s)
            qq = _dot(q, q, np.empty(m))
            cyd = R - w
            nv = qq * (1.0 / R)
            nv -= w
            inv2 = qq + R * R
            w *= 2.0 * R
            inv2 -= w
            np.reciprocal(inv2, out=inv2)
            return None, nv, cyd, inv2
        y, v, cyd = self._area_point(Ld, p, u1, u2)
        m = v.shape[1]
        nv = _dot(v, n, np.empty(m, self.dt))
        inv2 = _dot(v, v, np.empty(m, self.dt))
        np.reciprocal(inv2, out=inv2)
        return y, nv, cyd, inv2

    def _sample_sphere_cone(self, Ld, p, u1, u2):
        """Uniform in the cone a sphere light subtends from p, for p outside it (the predicate
        of ``tracer.cone_sampled``); points on or in it sample its area."""
        dt = self.dt
        c, r = Ld["c"][:, None], Ld["r"]
        vc = c - p
        dc2 = vc[0] * vc[0] + vc[1] * vc[1] + vc[2] * vc[2]
        out = cone_sampled(dc2, r, Ld["inward"], self.cfg)
        dc = np.sqrt(dc2)
        axis = vc / np.maximum(dc, 1e-30)
        cos_max = np.sqrt(np.maximum(0.0, 1.0 - (r / np.maximum(dc, r)) ** 2))
        z = 1.0 - u1 * (1.0 - cos_max)
        rad = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        cph, sph = self._cos_sin(u2)
        x, yl = rad * cph, rad * sph
        # frame about the axis (Duff et al. 2017)
        sign = np.where(axis[2] >= 0, 1.0, -1.0).astype(dt)
        a = -1.0 / (sign + axis[2])
        b = axis[0] * axis[1] * a
        wi = np.stack([x * (1.0 + sign * axis[0] ** 2 * a) + yl * b + z * axis[0],
                       x * (sign * b) + yl * (sign + axis[1] ** 2 * a) + z * axis[1],
                       x * (-sign * axis[0]) + yl * (-axis[1]) + z * axis[2]]).astype(dt)
        oc = p - c
        b2 = oc[0] * wi[0] + oc[1] * wi[1] + oc[2] * wi[2]
        disc = np.maximum(b2 * b2 - (dc2 - r * r), 0.0)
        dist = (-b2 - np.sqrt(disc)).astype(dt)
        inv_pl = (S.TWO_PI * (1.0 - cos_max)).astype(dt) * out
        y = wi * dist
        y += p
        if not out.all():
            yA, wA, iA = self._sample_area(Ld, p, u1, u2)
            sel = out[None, :]
            y, wi, inv_pl = np.where(sel, y, yA), np.where(sel, wi, wA), np.where(out, inv_pl, iA)
        return y, wi, inv_pl

    # ------------------------------------------------------------ estimator pieces
    def _weight(self, r, x=None):
        """MIS weight 1 / (1 + r^2) (power) or 1 / (1 + r) (balance) of a technique whose density is
        1/r times the other's: the heuristic divided through by its own density, so infinite
        or zero densities need no special case (r = 0: weight 1; r = inf: weight 0). With ``x``:
        x times the weight, in place in x (one division instead of a reciprocal and a product)."""
        if self.cfg.heuristic == "power":
            r *= r
        r += 1.0
        if x is None:
            return np.reciprocal(r, out=r)
        x /= r
        return x

    def _q(self, wmax, beta_wmax, alb_q, rr_on):
        """Russian-roulette survival probability (None: no roulette at any of these vertices), from
        the largest channel of the sample weight (``weight``), of throughput times it
        (``throughput``), or the material's albedo bound (``albedo``); 1 where ``rr_on`` is False."""
        if rr_on is None:
            return None
        rr = self.cfg.rr
        if rr == "albedo":
            q = alb_q
        elif rr == "weight":
            q = np.minimum(wmax, 1.0)
        else:
            q = np.minimum(beta_wmax, 0.95)
        return q if rr_on is True else np.maximum(q, ~rr_on)

    # ------------------------------------------------------------ trace
    def run(self, n_paths, camera, rng):
        """Radiance (nc, n_paths), in the kernel's dtype, of ``n_paths`` camera paths: with
        ``nc = 1`` (``self.colour`` set) the radiance is that one row times ``self.colour``.

        ``camera(a, b, rng)`` gives the unit directions (3, b - a) of paths a..b-1
        (all from the camera origin). Paths are admitted ``cfg.chunk`` at a time
        into a pool; when fewer than 1/16 of a chunk are left, the next chunk
        joins them, so the few long paths of a chunk ride along with the next
        one instead of running near-empty bounces of their own (a bounce costs
        ~100 ufunc calls whatever its size). A path that ends has its radiance
        written out at once and stays in the pool as dead weight until more
        than 1/8 of the pool is dead: compaction copies the whole state, so it
        is done rarely rather than after every death. Throughput that overflows
        (float32, infinite-variance estimators) gives a non-finite sample, which
        the renderer counts and reports."""
        cfg, dt, nc = self.cfg, self.dt, self.nc
        self._out = np.zeros((nc, n_paths), dt)
        origin = np.asarray(self.C.scene.camera.origin, dt)[:, None]
        cap = cfg.chunk
        # state rows: 0-2 origin, 3-5 direction, then nc rows throughput, nc rows
        # radiance, the pdf (x q) of the sampled direction (inf: camera ray), vertices so far
        rows = 8 + 2 * nc
        self._st = np.empty((rows, 0), dt)
        self._idx = np.empty(0, np.int64)
        self._live, self._n_live = None, 0
        self._from = None           # a flat object every live ray starts on, if any
        self._dmin = self._dmax = 0
        self._fresh = False         # the pool holds camera rays (the bounce after an admission)
        nxt = 0
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            while True:
                if nxt < n_paths and self._n_live <= cap // 16:
                    self._compact()
                    k = min(cap, n_paths - nxt)
                    new = np.empty((rows, k), dt)
                    new[0:3] = origin
                    new[3:6] = camera(nxt, nxt + k, rng)
                    new[6:6 + nc] = 1.0
                    new[6 + nc:6 + 2 * nc] = 0.0
                    new[6 + 2 * nc] = np.inf
                    new[7 + 2 * nc] = 0.0
                    if self._n_live:
                        self._st = np.concatenate([self._st, new], axis=1)
                        self._idx = np.concatenate([self._idx, np.arange(nxt, nxt + k)])
                    else:
                        self._st, self._idx = new, np.arange(nxt, nxt + k)
                    # bounds of the vertex count over the pool (dead paths included)
                    self._dmax = self._dmax if self._n_live else 0
                    self._dmin = 0
                    self._n_live += k
                    self._from = None
                    self._fresh = True
                    nxt += k
                if self._n_live == 0:
                    break
                self._bounce(rng)
                if self._live is not None and self._idx.size - self._n_live > self._idx.size // 8:
                    self._compact()
        out, self._out, self._st, self._idx = self._out, None, None, None
        return out

    def _kill(self, mask, unlit=None):
        """Ends the live paths where mask is True: their radiance is final. ``unlit``: paths
        known to carry no radiance yet (camera rays), whose output slot is already 0."""
        live = self._live
        newly = mask if live is None else mask & live
        self._live = ~mask if live is None else live & ~mask
        write = newly if unlit is None else newly & ~unlit
        k = np.flatnonzero(write)
        self._n_live -= int(np.count_nonzero(newly)) if unlit is not None else k.size
        if k.size:
            di = self._idx[k]
            for r in range(self.nc):
                self._out[r][di] = self._st[6 + self.nc + r].take(k)

    def _compact(self, *extra):
        """Drops the dead paths from the pool; returns the per-path arrays ``extra`` (last axis
        along the pool; scalars pass through) compacted alike."""
        if self._live is None:
            return list(extra)
        keep = np.flatnonzero(self._live)
        self._st, self._idx = np.take(self._st, keep, axis=1), self._idx[keep]
        self._live = None
        return [x if np.ndim(x) == 0 or x.shape[-1] == 1 else x[..., keep] for x in extra]

    def _rows(self, st):
        """Views of the state block: origin, direction, throughput, radiance, pdf, vertex count."""
        nc = self.nc
        return st[0:3], st[3:6], st[6:6 + nc], st[6 + nc:6 + 2 * nc], st[6 + 2 * nc], st[7 + 2 * nc]

    def _bounce(self, rng):
        cfg, dt = self.cfg, self.dt
        brdf = cfg.direction == "brdf"
        explicit = cfg.uses_light_sampling and self.C.n_lights > 0
        fault = cfg.fault
        st = self._st
        n = st.shape[1]
        nc = self.nc
        o, d, beta, L, pb, depth = self._rows(st)
        # camera rays (pdf inf) are in the pool only in the bounce after an admission
        camera_rays = ~np.isfinite(pb) if self._fresh else None
        cams = camera_rays is not None and bool(camera_rays.any())
        only_cams = cams and bool(camera_rays.all())
        self._fresh = False
        if only_cams:
            # a fresh pool: every ray starts at the camera, so origin terms are constants
            t, obj = self.intersect(o[:, :1], d, 0.0)
        else:
            teps = self.eps if not cams else np.where(camera_rays, 0.0, self.eps).astype(dt)
            t, obj = self.intersect(o, d, teps, skip=self._from, on_enclosure=not cams)
        if obj is not None:
            miss = obj < 0
            if miss.any():
                self._kill(miss, unlit=camera_rays if cams else None)
                if self._n_live == 0:
                    return
                if self._n_live < n // 4:
                    # most rays left the scene (light over a plane): the rest of the bounce
                    # runs on the survivors only
                    t, obj, camera_rays = self._compact(t, obj, camera_rays)
                    st = self._st
                    n = st.shape[1]
                    o, d, beta, L, pb, depth = self._rows(st)
                else:
                    # dead paths stay in the pool: give them a finite hit on some object
                    t[miss] = 0.0
                    obj[miss] = obj[np.argmin(miss)]
        one = obj is None or bool((obj == obj[0]).all())
        k0 = 0 if obj is None else int(obj[0])
        if self.any_cone:
            p = d * t                   # the emission pdf of a cone-sampled light needs the old origin
            p += o
        else:
            p = o                       # the hit point overwrites the origin in place, a row at a
            tmp = np.empty(n, dt)       # time (a (3, n) temporary triples the cache footprint)
            for i in range(3):
                np.multiply(d[i], t, out=tmp)
                p[i] += tmp
        # ---- emission where rays hit the front of a light
        if one:
            ng = self.normals(None, p, k0)
            if obj is None:
                # inward sphere: n = -(p - c) / R and (p - c).d = (o - c).d + t
                cos_o = self._b
                cos_o += t
                cos_o *= 1.0 / self.shapes[0][5]
            else:
                cos_o = np.negative(_dot(ng, d, np.empty(n, dt)))
            all_front = self._emission(k0, o, t, cos_o, pb, beta, L, cams, only_cams)
        else:
            all_front = None
            self._emission_some(obj, o, d, t, p, pb, beta, L, cams)
        depth += 1
        self._dmin += 1
        self._dmax += 1
        # ---- paths at the depth limit, and paths on black surfaces, end here
        limit = HARD_MAX_DEPTH if cfg.max_depth is None else min(cfg.max_depth, HARD_MAX_DEPTH)
        at_limit = None
        if self._dmax >= limit:                  # (the pool's depth bounds skip the test otherwise)
            at_limit = depth >= limit
            if cfg.max_depth is None or cfg.max_depth > HARD_MAX_DEPTH:
                self.truncated += int((at_limit if self._live is None else at_limit & self._live).sum())
        if one and self.black[k0]:
            self._kill(np.ones(n, bool))
            return
        ends = at_limit if one else (self.black[obj] if at_limit is None else at_limit | self.black[obj])
        if ends is not None and ends.any():
            self._kill(ends)
            if self._n_live == 0:
                return
        if not one:
            # dead paths take a live path's object, so that a bounce whose live
            # paths all sit on one object runs as a one-object bounce
            if self._live is not None:
                obj[~self._live] = obj[np.argmax(self._live)]
            one = bool((obj == obj[0]).all())
            k0 = int(obj[0])
            ng = self.normals(None if one else obj, p, k0)
            cos_o = np.negative(_dot(ng, d, np.empty(n, dt)))
            all_front = None
        if one:
            alb, alb_q, amax = self.alb_col[k0], float(self.alb_q[k0]), self.amax[k0]
        else:
            alb = self.albedo[obj].T.astype(dt)
            alb_q = self.alb_q[obj].astype(dt)
            amax = self.amax[obj]
        # shading normal on the side of wo (nothing to turn where the emission test saw only fronts)
        if not all_front:
            back = cos_o < 0
            if back.any():
                ng[:, back] *= -1.0
        # ---- Russian roulette applies from vertex rr_depth on
        rr_on = None
        if cfg.rr != "none" and self._dmax >= cfg.rr_depth:
            rr_on = True if self._dmin >= cfg.rr_depth else depth >= cfg.rr_depth
        bw = None
        if rr_on is not None and cfg.rr == "throughput" and brdf:
            bw = (beta * alb)[0] if nc == 1 else (beta * alb).max(axis=0)
        # with cosine sampling of a Lambertian surface the weight is the albedo, so q does not
        # depend on the direction: one q serves light sampling's MIS weight and the roulette
        q_brdf = self._q(amax, bw, alb_q, rr_on) if brdf else None
        # uniforms: float32 ones for the direction (rows 0, 1) and the light point (2, 3); in the
        # kernel's dtype for decisions, the roulette and the light pick (in float64, 2^-53 steps:
        # a survival probability rounded to 2^-23 would bias 1/q by up to 1e-7)
        n_dec = (rr_on is not None) + (explicit and self.select)
        us = self.uniform(rng, 4 if explicit else 2, n, single=True)
        ud = self.uniform(rng, n_dec, n) if n_dec else None
        # ---- next-event estimation
        if explicit:
            self._nee(p, ng, beta, L, alb, amax, alb_q, bw, rr_on, q_brdf, us[2:4],
                      ud[n_dec - 1] if self.select else None, k0 if one else None)
        # ---- continue: Russian roulette first where q does not depend on the direction (cosine
        # sampling of a Lambertian surface), so the paths it ends sample no direction: at
        # rr_depth typically most of them (q = min(max beta, 0.95) after a few bounces)
        if brdf and q_brdf is not None and fault != "cosine-as-uniform":
            survive = ud[0] < q_brdf
            if not survive.all():
                self._kill(~survive)
                if self._n_live == 0:
                    return
                if self._n_live < n // 2:
                    ng, alb, q_brdf, us, ud, p_ = self._compact(ng, alb, q_brdf, us, ud, None if p is o else p)
                    st = self._st
                    n = st.shape[1]
                    o, _, beta, _, pb, _ = self._rows(st)
                    p = o if p_ is None else p_
        # ---- continue: sample a direction, Russian roulette
        # the next direction, in place of d
        if brdf:
            s, cos_i, good = self._cosine_direction(us[0], us[1], ng, out=st[3:6])
            wscal = cos_i * 2.0 if fault == "cosine-as-uniform" else None   # weight = albedo * 2 cos
            pdf = cos_i
            pdf *= S.INV_PI                           # (in place: cos_i is not needed again)
        else:
            s = self._unit_sphere(us[0], us[1], out=st[3:6])
            cos_i = _dot(s, ng, np.empty(n, dt))
            s[:, cos_i < 0] *= -1.0                   # uniform on n's hemisphere
            np.abs(cos_i, out=cos_i)
            pdf = np.full(n, S.INV_TWO_PI, dt)
            wscal = cos_i * 2.0 if fault != "no-cos" else np.full(n, 2.0, dt)
            good = cos_i > 0
        q = None
        if rr_on is not None:
            if wscal is None:
                q = q_brdf                            # the roulette was played above
            else:
                bww = (beta * (alb * wscal)).max(axis=0) if cfg.rr == "throughput" else None
                q = self._q(amax * wscal, bww, alb_q, rr_on)
                good &= ud[0] < q
        # the new state, in place: origin <- p, direction <- s, beta *= weight / q, pdf <- q pdf
        if p is not o:
            st[0:3] = p
        if wscal is not None:
            beta *= wscal
        beta *= alb
        if q is not None:
            if fault != "no-rr-division":
                beta /= q
            if cfg.mis_rr:
                pdf *= q
        st[6 + 2 * nc] = pdf
        if not good.all():
            self._kill(~good)
        self._from = k0 if one else None

    def _emission(self, k0, o, t, cos_o, pb, beta, L, cams, only_cams=False):
        """Adds emission where rays that all hit object k0 hit the front of it, if it is a light.
        Camera rays (pdf inf) count it in full; later rays with their MIS weight, or not at
        all under ``explicit`` (light sampling counted it; this class has no delta lobes)."""
        emission = self.cfg.emission
        li = self.obj_light[k0]
        if li < 0 or (emission == "explicit" and not cams):
            return None
        front = cos_o > 0
        all_front = bool(front.all())
        w = None if all_front else front.astype(self.dt)
        if only_cams:
            pass                                    # camera rays count emission in full
        elif emission == "explicit":
            w = ~np.isfinite(pb) & front
        elif emission == "mis":
            # back-facing hits (cos_o <= 0) get weight 0 from ``front`` below
            r = self.light_pdf_at_hit(li, o, t, cos_o)
            r /= pb                                 # camera rays: pb = inf, weight 1
            wm = self._weight(r)
            if w is not None:
                wm *= w
            if cams or not all_front:
                np.fmax(wm, 0.0, out=wm)            # 0 where both densities are infinite
            w = wm
        le = self.emit[k0][:, None]
        if w is None:
            contrib = beta * le
        else:
            contrib = beta * w
            if self.nc > 1 or le[0, 0] != 1.0:
                contrib *= le
        L += contrib
        return all_front

    def _emission_some(self, obj, o, d, t, p, pb, beta, L, cams):
        """Emission for rays that hit several objects: only the paths that hit a light are touched."""
        emission = self.cfg.emission
        if emission == "explicit" and not cams:
            return
        li_hit = self.obj_light[obj]
        lit = li_hit >= 0
        if self._live is not None:
            lit &= self._live
        if emission == "explicit":
            lit &= ~np.isfinite(pb)
        sel = np.flatnonzero(lit)
        if sel.size == 0:
            return
        ps, ds = p[:, sel], d[:, sel]
        ng = self.normals(obj[sel], ps, 0)
        cos_o = -(ng[0] * ds[0] + ng[1] * ds[1] + ng[2] * ds[2])
        contrib = beta[:, sel] * self.emit[obj[sel]].T
        w = (cos_o > 0).astype(self.dt)
        if emission == "mis":
            lis = li_hit[sel]
            for li in np.unique(lis):
                s2 = np.flatnonzero(lis == li)
                g = sel[s2]
                r = self.light_pdf_at_hit(int(li), o[:, g], t[g], cos_o[s2])
                r /= pb[g]
                w[s2] *= self._weight(r)
            np.fmax(w, 0.0, out=w)
        contrib *= w
        L[:, sel] += contrib

    def _nee(self, p, ng, beta, L, alb, amax, alb_q, bw, rr_on, q_brdf, u, upick, k0):
        """One shadow ray per light, or to one picked light, added to L with its MIS weight.
        With G = cos_i / p_l the sample is beta fr Le G; the MIS weight against BSDF
        sampling (density q p_b: RR decides whether that direction would be continued)
        is the heuristic of r = q p_b / p_l."""
        cfg, C, dt = self.cfg, self.C, self.dt
        if self.select:
            pick, _ = S.sample_discrete(upick, self.pmf)
            groups = [(li, np.flatnonzero(pick == li)) for li in range(C.n_lights)]
        else:
            groups = [(li, None) for li in range(C.n_lights)]
        mis = cfg.emission == "mis"
        brdf = cfg.direction == "brdf"

        def sub(x):
            return x if (g is None or np.ndim(x) == 0 or x.shape[-1] == 1) else x[..., g]

        for li, g in groups:
            if g is not None and g.size == 0:
                continue
            pg, ngg = sub(p), sub(ng)
            Ld = self.light_data[li]
            scale = 1.0 / float(self.pmf[li])
            if cfg.fault == "light-pdf-x2":
                scale *= 0.5
            if brdf and not Ld.get("cone") and cfg.fault != "no-cos":
                # area sampling with cosine BSDF sampling, without normalising wi: with
                # v = y - p, G = cos_i cos_y A / |v|^2 = (n.v)(n_y.v) A / |v|^4 (no square root)
                y, G, cyd, inv2 = self._area_terms(Ld, pg, ngg, sub(u[0]), sub(u[1]))
                m = G.shape[0]
                np.maximum(G, 0.0, out=G)
                np.maximum(cyd, 0.0, out=cyd)
                G *= cyd
                G *= inv2
                G *= inv2
                G *= Ld["area"] * scale
            else:
                y, wi, inv_pl = self.sample_light(Ld, pg, sub(u[0]), sub(u[1]))
                if scale != 1.0:
                    inv_pl *= scale
                m = wi.shape[1]
                cos_i = _dot(wi, ngg, np.empty(m, dt))
                G = (np.maximum(cos_i, 0.0) if cfg.fault != "no-cos" else (cos_i > 0).astype(dt))
                G *= inv_pl
            if mis:
                # r = q p_b / p_l; with p_b = cos_i / pi that is q G / pi (G = 0: weight irrelevant)
                r = G * S.INV_PI if (brdf and cfg.fault != "no-cos") else \
                    (cos_i * S.INV_PI if brdf else np.full(m, S.INV_TWO_PI, dt)) * inv_pl
                if cfg.mis_rr and rr_on is not None:
                    # q of continuing along wi
                    if brdf:
                        r *= sub(q_brdf)
                    else:
                        w2 = 2.0 * np.maximum(cos_i, 0.0)
                        bwg = (sub(beta) * (sub(alb) * w2)).max(axis=0) if cfg.rr == "throughput" else None
                        r *= self._q(sub(amax) * w2, bwg, sub(alb_q), rr_on if rr_on is True else sub(rr_on))
                self._weight(r, G)
            np.fmax(G, 0.0, out=G)                  # 0 for degenerate samples (light point = p)
            shapes = [] if C.visibility_certain else self.occluders(li, k0)
            if shapes:
                okk = np.flatnonzero(G > 0)
                o = pg[:, okk] + ngg[:, okk] * self.eps
                blocked = self.occluded(o, y[:, okk], shapes)
                G[okk[blocked]] = 0.0
            contrib = sub(beta) * (sub(alb) * (self.emit[C.lights[li].obj][:, None] * S.INV_PI))
            contrib *= G
            if g is None:
                L += contrib
            else:
                L[:, g] += contrib
