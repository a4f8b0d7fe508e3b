"""The wavefront path loop: arrays of paths, one bounce per iteration.

Each iteration intersects every live path, then in sections: environment on
escape, emission on hit (MIS-weighted), light sampling (shadow rays),
direction sampling, Russian roulette, and compaction of the paths that ended.
Names follow pbrt: ``beta`` throughput, ``p_b`` BSDF pdf, ``p_l`` light pdf,
both per steradian at the shading point.
"""
from __future__ import annotations


import numpy as np

from . import materials as M
from . import sampling as S
from .compiled import Compiled, light_selection
from .config import EstimatorConfig
from .precision import precision


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def intersect(C: Compiled, o, d, tmax=None, t_eps=0.0):
    """Closest hit with t in (t_eps, tmax): returns (t, object index or -1)."""
    n = len(o)
    t = np.full(n, np.inf) if tmax is None else tmax.copy()
    obj = np.full(n, -1, dtype=np.int64)
    for k in range(len(C.sph_r)):
        oc = o - C.sph_c[k]
        b = _dot(oc, d)
        cc = _dot(oc, oc) - C.sph_r[k] ** 2
        disc = b * b - cc
        sq = np.sqrt(np.maximum(disc, 0.0))
        t0 = -b - sq
        tk = np.where(t0 > t_eps, t0, -b + sq)
        hit = (disc >= 0) & (tk > t_eps) & (tk < t)
        t = np.where(hit, tk, t)
        obj[hit] = C.sph_obj[k]
    for k in range(len(C.rect_obj)):
        nk = C.rect_n[k]
        den = d @ nk
        with np.errstate(divide="ignore", invalid="ignore"):
            tk = ((C.rect_c[k] - o) @ nk) / den
        q = o + tk[:, None] * d - C.rect_c[k]
        s = q @ C.rect_a0[k]
        u = q @ C.rect_a1[k]
        hit = (den != 0) & (tk > t_eps) & (tk < t) & (s >= 0) & (s <= 1) & (u >= 0) & (u <= 1)
        t = np.where(hit, tk, t)
        obj[hit] = C.rect_obj[k]
    for k in range(len(C.disk_obj)):
        nk = C.disk_n[k]
        den = d @ nk
        with np.errstate(divide="ignore", invalid="ignore"):
            tk = ((C.disk_c[k] - o) @ nk) / den
        q = o + tk[:, None] * d - C.disk_c[k]
        hit = (den != 0) & (tk > t_eps) & (tk < t) & (_dot(q, q) <= C.disk_r[k] ** 2)
        t = np.where(hit, tk, t)
        obj[hit] = C.disk_obj[k]
    return t, obj


def geometric_normal(C: Compiled, obj, p):
    n = np.empty_like(p)
    for k in range(len(C.sph_r)):
        sel = obj == C.sph_obj[k]
        if sel.any():
            v = (p[sel] - C.sph_c[k]) / C.sph_r[k]
            n[sel] = -v if C.sph_in[k] else v
    for k in range(len(C.rect_obj)):
        n[obj == C.rect_obj[k]] = C.rect_n[k]
    for k in range(len(C.disk_obj)):
        n[obj == C.disk_obj[k]] = C.disk_n[k]
    return n


def cone_sampled(dc2, r, inward: bool, cfg) -> np.ndarray:
    """Whether a sphere light is sampled by solid angle (cone) from points at
    squared distance dc2 from its centre. Sampling and the pdf of a BSDF hit
    must use this one predicate: two different inside/outside tests (say,
    one with a margin and one without) disagree for points on the sphere
    itself, and the MIS weights then no longer sum to one."""
    if cfg.sphere_sampling != "solid_angle" or inward:
        return np.zeros(np.shape(dc2), bool)
    return dc2 > r * r * (1.0 + 1e-6)


def _mis(p_a, p_b, power: bool):
    """Weight of the technique with density p_a against p_b (balance or power)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if power:                     # (a square beyond float64 is inf: w is then 1 or 0 in the limit)
            p_a, p_b = p_a * p_a, p_b * p_b
        w = p_a / (p_a + p_b)
    return np.where(np.isfinite(p_a) & (p_a > 0), np.where(np.isfinite(w), w, 1.0), 0.0)


HARD_MAX_DEPTH = 4096
"""Paths still alive after this many vertices are stopped and *counted*
(``PathTracer.truncated``): a ray caught by total internal reflection at the
critical angle, under a survival rule that keeps q = 1, would never end."""

LOSSY_MAX_DEPTH = 1 << 17
"""The cap where every path ends by itself (:func:`hard_depth`). ``furnace stress``
showed what 4096 costs a correct estimator there: in a closed furnace of albedo
rho a path outlives N vertices with probability rho^N, so 4096 biased rho = 0.999
by -1.6% and rho = 0.9999 by -66%; at 2^17 the loss is 2e-6 at 0.9999."""


def _lossy(scene) -> bool:
    """Every scattering surface is Lambertian (or black) with albedo < 1 in every channel."""
    for o in scene.objects:
        m = o.material
        if m.kind == "black":
            continue
        if m.kind != "lambertian" or max(m.albedo) >= 1.0:
            return False
    return True


def hard_depth(C, cfg) -> int:
    """The hard vertex cap for ``cfg`` on a compiled scene: ``LOSSY_MAX_DEPTH`` where every path
    ends by itself (Mitsuba's throughput rule keeps q <= 0.95; the albedo and weight rules have
    q <= the albedo, < 1 on a lossy Lambertian scene), else ``HARD_MAX_DEPTH`` (a q = 1 trap would
    otherwise cost 2^17 bounces)."""
    return LOSSY_MAX_DEPTH if cfg.rr == "throughput" or _lossy(C.scene) else HARD_MAX_DEPTH


class PathTracer:
    """Renders a compiled scene with one estimator configuration."""

    def __init__(self, C: Compiled, cfg: EstimatorConfig):
        self.C, self.cfg = C, cfg
        self.prec = precision(cfg.dtype, C.scene_radius, C.scale)
        self.dt, self.eps = self.prec.dt, self.prec.eps
        if cfg.fault == "absolute-ray-offset":
            self.eps = 1e-4
        self.pmf, self.select = light_selection(C, cfg.light_pick)
        self.truncated = 0
        self.hard_depth = hard_depth(C, cfg)
        self.env_li = next((i for i, lt in enumerate(C.lights) if lt.kind == "environment"), -1)
        # pixels whose every ray leaves a scene without an environment light: their samples are 0,
        # and ``render_sums`` traces none of them (None: no such pixel; set by ``make_tracer``)
        self.dark = None

    # ------------------------------------------------------------ lights
    def _cone_solid_angle(self, cos_max):
        """The cone's 1 - cos(theta_max), floored at 1e-300 (in float32 under the planted fault
        ``cone-pdf-float32``: 0 once r / d < ~3e-4, and the cone pdf 1 / (2 pi (1 - cos)) overflows)."""
        if self.cfg.fault == "cone-pdf-float32":
            one = np.float32(1.0)
            return np.maximum((one - np.asarray(cos_max, np.float32)).astype(float), 1e-300)
        return np.maximum(1.0 - cos_max, 1e-300)

    def light_pdf_at_hit(self, li, o, p, n_hit, d, t):
        """p_l per steradian at o of light ``li`` producing the hit at p, times its pick probability."""
        C, lt = self.C, self.C.lights[li]
        area = lt.area
        if lt.kind == "sphere":
            k = lt.shape
            c, r = C.sph_c[k], C.sph_r[k]
            dc2 = _dot(o - c, o - c)
            outside = cone_sampled(dc2, r, bool(C.sph_in[k]), self.cfg)
            if outside.any():
                cos_max = np.sqrt(np.maximum(0.0, 1.0 - r * r / np.where(outside, dc2, 1.0)))
                if self.cfg.fault == "cone-pdf-float32":
                    cos_max = np.sqrt(np.maximum(0, 1 - np.float32(r * r) / np.where(outside, dc2, 1.0).astype(np.float32)))
                p_cone = 1.0 / (S.TWO_PI * self._cone_solid_angle(cos_max))
        cos_y = np.abs(_dot(n_hit, d))
        with np.errstate(divide="ignore"):
            pa = t * t / (cos_y * area)
        if lt.kind == "sphere" and outside.any():
            pa = np.where(outside, p_cone, pa)
        return pa * self.pmf[li]

    def sample_light(self, li, p, u1, u2):
        """Returns (wi, dist, Le (n,3), p_l per sr incl. pick, is_delta)."""
        C, lt = self.C, self.C.lights[li]
        n = len(p)
        pick = self.pmf[li]
        if lt.kind == "environment":
            wi = S.sample_uniform_sphere(u1, u2)
            return wi, np.full(n, np.inf), np.broadcast_to(lt.radiance, (n, 3)), np.full(n, pick * S.INV_FOUR_PI), False
        if lt.kind == "point":
            v = lt.position - p
            dist = np.sqrt(_dot(v, v))
            wi = v / dist[:, None]
            return wi, dist, lt.radiance[None, :] / (dist * dist)[:, None], np.full(n, pick), True
        k = lt.shape
        if lt.kind == "sphere":
            c, r, inward = C.sph_c[k], C.sph_r[k], C.sph_in[k]
            vc = c - p
            outside = cone_sampled(_dot(vc, vc), r, bool(inward), self.cfg)
            if outside.all():
                return self._sample_sphere_cone(lt, c, r, p, u1, u2, pick, outside)
            if outside.any():   # some points outside, some on or in the sphere: each its own technique
                out = self._sample_sphere_cone(lt, c, r, p, u1, u2, pick, outside)
                inn = self._sample_sphere_area_from(lt, c, r, inward, p, u1, u2, pick)
                sel = outside[:, None]
                return (np.where(sel, out[0], inn[0]), np.where(outside, out[1], inn[1]),
                        np.where(sel, out[2], inn[2]), np.where(outside, out[3], inn[3]), False)
            return self._sample_sphere_area_from(lt, c, r, inward, p, u1, u2, pick)
        elif lt.kind == "rectangle":
            y = S.sample_parallelogram_area(u1, u2, C.rect_c[k], C.rect_e0[k], C.rect_e1[k])
            ny = np.broadcast_to(C.rect_n[k], y.shape)
        else:
            t, b = S.frame_from_normal(C.disk_n[k][None, :])
            xy = S.sample_disk_area(u1, u2) * C.disk_r[k]
            y = C.disk_c[k] + xy[:, :1] * t + xy[:, 1:] * b
            ny = np.broadcast_to(C.disk_n[k], y.shape)
        area = lt.area
        v = y - p
        dist = np.sqrt(_dot(v, v))
        wi = v / dist[:, None]
        cos_y = -_dot(ny, wi)
        front = cos_y > 0
        with np.errstate(divide="ignore"):
            p_l = np.where(front, dist * dist / (cos_y * area), np.inf) * pick
        le = np.where(front[:, None], lt.radiance[None, :], 0.0)
        return wi, dist, le, p_l, False

    def _sample_sphere_area_from(self, lt, c, r, inward, p, u1, u2, pick):
        y = S.sample_sphere_area(u1, u2, c, r)
        ny = (y - c) / r
        if inward:
            ny = -ny
        v = y - p
        dist = np.sqrt(_dot(v, v))
        wi = v / np.maximum(dist, 1e-300)[:, None]
        cos_y = -_dot(ny, wi)
        front = (cos_y > 0) & (dist > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            p_l = np.where(front, dist * dist / (cos_y * lt.area), np.inf) * pick
        le = np.where(front[:, None], lt.radiance[None, :], 0.0)
        return wi, dist, le, p_l, False

    def _sample_sphere_cone(self, lt, c, r, p, u1, u2, pick, outside):
        vc = c - p
        dc = np.sqrt(_dot(vc, vc))
        axis = vc / dc[:, None]
        cos_max = np.sqrt(np.maximum(0.0, 1.0 - (r / np.maximum(dc, r)) ** 2))
        if self.cfg.fault == "cone-pdf-float32":
            cos_max = np.sqrt(np.maximum(0, 1 - (np.float32(r) / np.maximum(dc, r).astype(np.float32)) ** 2))
        t, b = S.frame_from_normal(axis)
        wi = S.to_world(S.sample_cone(u1, u2, cos_max), t, b, axis)
        # distance to the first intersection with the sphere along wi
        oc = p - c
        bb = _dot(oc, wi)
        disc = np.maximum(bb * bb - (_dot(oc, oc) - r * r), 0.0)
        dist = -bb - np.sqrt(disc)
        p_l = pick / (S.TWO_PI * self._cone_solid_angle(cos_max))
        le = np.where(outside[:, None], lt.radiance[None, :], 0.0)
        return wi, dist, le, np.where(outside, p_l, np.inf), False

    def occluded(self, o, p, wi, dist):
        """Shadow test from the offset origin ``o`` to the light point
        ``p + dist * wi`` (or to infinity along wi). The segment is re-aimed
        from ``o`` at the light point: keeping wi from the un-offset point
        would make grazing light points occlude themselves."""
        if self.C.visibility_certain:
            return np.zeros(len(o), bool)
        finite = np.isfinite(dist)
        d = wi.copy()
        tmax = np.full(len(o), np.inf)
        if finite.any():
            y = p[finite] + dist[finite, None] * wi[finite]
            v = y - o[finite]
            dv = np.sqrt(_dot(v, v))
            d[finite] = v / dv[:, None]
            tmax[finite] = dv * self.prec.shrink
        _, obj = intersect(self.C, o, d, tmax)
        return obj >= 0

    # ------------------------------------------------------------ material
    @staticmethod
    def mixture_eval(comps, wo, wi, mode):
        """(f = sum w_c fr_c, p_b = sum w_c p_c) over non-delta components."""
        f = np.zeros(wo.shape[:1] + (3,))
        pb = np.zeros(wo.shape[:1])
        for c in comps:
            if c.delta:
                continue
            f += c.weight * M.eval_fr(c, wo, wi)
            pb += c.weight * M.pdf_sa(c, wo, wi, mode)
        return f, pb

    def rr_q(self, comps, weight_mix, beta_next, depth):
        """Survival probability for continuing after sampling (1 before rr_depth)."""
        cfg = self.cfg
        if cfg.rr == "none" or depth < cfg.rr_depth:
            return np.ones(len(weight_mix))
        if cfg.rr == "albedo":
            return np.full(len(weight_mix), min(1.0, sum(c.weight * c.albedo_bound for c in comps)))
        if cfg.rr == "weight":
            return np.clip(np.max(weight_mix, axis=1), 0.0, 1.0)
        return np.minimum(np.max(beta_next, axis=1), 0.95)

    # ------------------------------------------------------------ trace
    def trace(self, o, d, rng):
        cfg, C = self.cfg, self.C
        dt = self.dt
        n0 = len(o)
        Ltot = np.zeros((n0, 3))
        idx = np.arange(n0)
        o = o.astype(dt)
        d = d.astype(dt)
        beta = np.ones((n0, 3), dt)
        prev_pb = np.full(n0, np.inf)   # pdf (x q) of the direction that led here; inf = delta or camera
        power = cfg.heuristic == "power"
        mode = "uniform" if cfg.direction == "uniform" else "brdf"
        depth = 0
        while idx.size:
            depth += 1
            # camera rays start in free space; later rays at a surface point: skip its self-hit
            t, obj = intersect(C, o, d, t_eps=0.0 if depth == 1 else self.eps)
            miss = obj < 0
            # ---- environment on escape
            if C.has_env and C.env is not None and miss.any():
                w = self._emission_weight(prev_pb[miss], self.pmf[self.env_li] * S.INV_FOUR_PI, power)
                if cfg.fault == "no-env-weight":
                    w = np.ones_like(w)
                Ltot[idx[miss]] += beta[miss] * C.env * w[:, None]
            hit = ~miss
            if not hit.all():
                idx, o, d, beta, prev_pb, t, obj = idx[hit], o[hit], d[hit], beta[hit], prev_pb[hit], t[hit], obj[hit]
            if idx.size == 0:
                break
            p = o + t[:, None].astype(dt) * d
            n_geo = geometric_normal(C, obj, p)
            wo = -d
            cos_o = _dot(n_geo, wo)
            # ---- emission where the ray hit a light
            if C.has_area:
                li_hit = C.obj_light[obj]
                lit = (li_hit >= 0) & (cos_o > 0)
                if lit.any():
                    if cfg.emission == "implicit":
                        w = np.ones(int(lit.sum()))
                    else:
                        w = np.zeros(int(lit.sum()))
                        sub = np.nonzero(lit)[0]
                        for li in np.unique(li_hit[sub]):
                            s2 = sub[li_hit[sub] == li]
                            # rays start exactly at the previous surface point (no offset), so this
                            # pdf is the one light sampling used there: the MIS weights sum to one
                            pl = self.light_pdf_at_hit(int(li), o[s2], p[s2], n_geo[s2], d[s2], t[s2])
                            if cfg.fault == "mis-ignores-pick":
                                pl = pl / self.pmf[li]
                            w[li_hit[sub] == li] = self._emission_weight(prev_pb[s2], pl, power)
                    Ltot[idx[lit]] += beta[lit] * C.obj_emit[obj[lit]] * w[:, None]
            if cfg.max_depth is not None and depth >= cfg.max_depth:
                break
            if depth >= self.hard_depth:
                self.truncated += int(idx.size)
                break
            # ---- scatter, object by object (each has one material)
            new_state = []
            present = np.nonzero(np.bincount(obj, minlength=len(C.obj_material)))[0]
            for k in present:
                comps = C.obj_material[k]
                if not comps:
                    continue
                if len(present) == 1:           # one material hit by every path: no gathers
                    res = self._scatter(comps, idx, p, n_geo, wo, cos_o, beta, depth, rng, Ltot, mode, power)
                else:
                    sel = np.nonzero(obj == k)[0]
                    res = self._scatter(comps, idx[sel], p[sel], n_geo[sel], wo[sel], cos_o[sel], beta[sel],
                                        depth, rng, Ltot, mode, power)
                if res is not None:
                    new_state.append(res)
            if not new_state:
                break
            idx, o, d, beta, prev_pb = (np.concatenate(x) for x in zip(*new_state))
        return Ltot

    def _sample_component(self, c, wo, u1, u2, mode):
        """``M.sample`` plus the deliberate faults of the ``broken:`` variants."""
        wl, w, pdf, dl = M.sample(c, wo, u1, u2, mode)
        if self.cfg.fault == "no-cos" and mode == "uniform":
            w = w / np.maximum(wl[:, 2:3], 1e-300) * (wl[:, 2:3] > 0)
        elif self.cfg.fault == "cosine-as-uniform" and c.kind == "lambertian" and mode == "brdf":
            w = M.eval_fr(c, wo, wl) * (wl[:, 2] * S.TWO_PI)[:, None]
        return wl, w, pdf, dl

    def _nee_weight(self, comps, f, cos_i, pb, beta, p_l, depth, power):
        """MIS weight of light samples against BSDF sampling, whose density is
        q p_b when ``mis_rr`` (q: the survival probability RR would give that direction)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            wmix = f * (cos_i / pb)[:, None]
        wmix = np.where(np.isfinite(wmix), wmix, 0.0)
        q = self.rr_q(comps, wmix, beta * wmix, depth) if self.cfg.mis_rr else 1.0
        return _mis(p_l, q * pb, power)

    def _continue_single(self, comps, idx, p, n_geo, wo, ns, tb, beta, depth, u, mode):
        """Direction sampling and RR for a material with one interaction
        (the common case), without selection masks."""
        cfg, dt = self.cfg, self.dt
        wl, weight, pdf, delta = self._sample_component(comps[0], wo, u[1], u[2], mode)
        q = self.rr_q(comps, weight, beta * weight, depth)
        alive = (u[3] < q) & np.any(weight > 0, axis=1)
        if not alive.any():
            return None
        a = None if alive.all() else alive
        take = (lambda x: x) if a is None else (lambda x: x[a])
        wi = S.to_world(take(wl), take(tb[0]), take(tb[1]), take(ns))
        qa = take(q)
        beta_new = take(beta) * take(weight) / (qa[:, None].astype(dt) if cfg.fault != "no-rr-division" else 1.0)
        pbs = np.where(take(delta), np.inf, take(pdf) * (qa if cfg.mis_rr else 1.0))
        # the next ray starts at the surface point itself; intersect() skips the
        # self-hit with t > eps (an offset origin would break MIS consistency)
        return take(idx), take(p), wi, beta_new, pbs

    def _emission_weight(self, prev_pb, p_l, power):
        e = self.cfg.emission
        delta = ~np.isfinite(prev_pb)
        if e == "implicit":
            return np.ones(len(prev_pb))
        if e == "explicit":
            return delta.astype(float)
        return np.where(delta, 1.0, _mis(prev_pb, p_l, power))

    def _scatter(self, comps, idx, p, n_geo, wo_w, cos_o, beta, depth, rng, Ltot, mode, power):
        cfg, C, dt = self.cfg, self.C, self.dt
        n = len(idx)
        ns = n_geo * np.where(cos_o < 0, -1.0, 1.0).astype(dt)[:, None]     # shading normal towards wo
        tb = S.frame_from_normal(ns)
        wo = S.to_local(wo_w, tb[0], tb[1], ns)
        has_smooth = any(not c.delta for c in comps)
        # ---- light sampling (next-event estimation)
        if cfg.uses_light_sampling and has_smooth and C.n_lights:
            past = None
            if not self.select:
                groups = [(li, np.arange(n)) for li in range(C.n_lights)]
            else:
                u_pick = rng.random(n)
                if cfg.fault == "pick-past-end":       # no clamp, no cdf[-1] = 1: u >= cdf[-1] is index n
                    pick = np.searchsorted(np.cumsum(self.pmf), u_pick, side="right")
                    past = pick >= C.n_lights
                    pick = np.where(past, 0, pick)     # ... which wraps to light 0 with probability 0
                else:
                    pick, _ = S.sample_discrete(u_pick, self.pmf)
                groups = [(li, np.nonzero(pick == li)[0]) for li in range(C.n_lights)]
            for li, g in groups:
                if g.size == 0:
                    continue
                full = g.size == n
                pg = p if full else p[g]
                u = rng.random((2, g.size), dtype=dt)
                wi_w, dist, le, p_l, is_delta = self.sample_light(li, pg, u[0], u[1])
                if past is not None and past[g].any():
                    p_l = np.where(past[g], 0.0, p_l)   # the probability read past the table's end
                if full:
                    wi = S.to_local(wi_w, tb[0], tb[1], ns)
                    f, pb = self.mixture_eval(comps, wo, wi, mode)
                else:
                    wi = S.to_local(wi_w, tb[0][g], tb[1][g], ns[g])
                    f, pb = self.mixture_eval(comps, wo[g], wi, mode)
                cos_i = np.maximum(wi[:, 2], 0.0)
                contrib = f * (cos_i if cfg.fault != "no-cos" else (cos_i > 0))[:, None] * le
                if cfg.fault == "light-pdf-x2":
                    p_l = 2.0 * p_l
                ok = (cos_i > 0) & np.any(contrib > 0, axis=1) & np.isfinite(p_l) & (dist > 0)
                if not ok.any():
                    continue
                if ok.all() and full and C.visibility_certain and not is_delta and cfg.emission == "mis":
                    # the common closed-scene case: no shadow rays, no compaction
                    w_l = self._nee_weight(comps, f, cos_i, pb, beta, p_l, depth, power)
                    Ltot[idx] += beta * contrib * (w_l / p_l)[:, None]
                    continue
                gg = g[ok]
                if not is_delta and cfg.emission == "mis":
                    w_l = self._nee_weight(comps, f[ok], cos_i[ok], pb[ok], beta[gg], p_l[ok], depth, power)
                else:
                    w_l = np.ones(len(gg))
                vis = ~self.occluded(p[gg] + self.eps * ns[gg], p[gg], wi_w[ok], dist[ok])
                with np.errstate(divide="ignore", invalid="ignore"):     # (a p_l of 0: the planted fault only)
                    Ltot[idx[gg]] += (beta[gg] * contrib[ok] * (w_l * vis / p_l[ok])[:, None])
        # ---- direction sampling: pick one interaction in proportion to its weight
        u = rng.random((4, n), dtype=dt)
        if len(comps) == 1 and comps[0].weight == 1.0 and comps[0].kind != "dielectric":
            return self._continue_single(comps, idx, p, n_geo, wo, ns, tb, beta, depth, u, mode)
        wi = np.zeros((n, 3), dt)
        weight = np.zeros((n, 3), dt)
        pb_sample = np.zeros(n)
        delta = np.zeros(n, bool)
        cum = 0.0
        for c in comps:
            sel = (u[0] >= cum) & (u[0] < cum + c.weight)
            cum += c.weight
            if not sel.any():
                continue
            if c.kind == "dielectric":
                tbg = S.frame_from_normal(n_geo[sel])
                wog = S.to_local(wo_w[sel], tbg[0], tbg[1], n_geo[sel])
                wl, w, pdf, dl = M.sample(c, wog, u[1][sel], u[2][sel], mode)
                wi[sel] = S.to_world(wl, tbg[0], tbg[1], n_geo[sel])
            else:
                wl, w, pdf, dl = self._sample_component(c, wo[sel], u[1][sel], u[2][sel], mode)
                wi[sel] = S.to_world(wl, tb[0][sel], tb[1][sel], ns[sel])
            weight[sel] = w
            pb_sample[sel] = pdf
            delta[sel] = dl
        if len(comps) > 1:
            # MIS needs the density of the whole non-delta mixture at the sampled direction
            smooth = ~delta & (pb_sample > 0)
            if smooth.any():
                wl = S.to_local(wi[smooth], tb[0][smooth], tb[1][smooth], ns[smooth])
                f, pb_mix = self.mixture_eval(comps, wo[smooth], wl, mode)
                pb_sample[smooth] = pb_mix
                with np.errstate(divide="ignore", invalid="ignore"):
                    wmix = f * (np.maximum(wl[:, 2], 0) / pb_mix)[:, None]
                weight_mix = weight.copy()
                weight_mix[smooth] = np.where(np.isfinite(wmix), wmix, 0.0)
            else:
                weight_mix = weight
        else:
            weight_mix = weight
        alive = (u[0] < cum) & np.any(weight > 0, axis=1)
        # ---- Russian roulette (q enters the stored pdf when mis_rr)
        q = self.rr_q(comps, weight_mix, beta * weight_mix, depth)
        alive &= u[3] < q
        if not alive.any():
            return None
        a = alive
        qa = q[a]
        beta_new = beta[a] * weight[a] / (qa[:, None].astype(dt) if cfg.fault != "no-rr-division" else 1.0)
        pbs = np.where(delta[a], np.inf, pb_sample[a] * (qa if cfg.mis_rr else 1.0))
        return idx[a], p[a], wi[a], beta_new, pbs
