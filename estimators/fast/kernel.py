"""The fast kernel's pool of paths and its bounce (emission, next-event
estimation, direction sampling, Russian roulette) for diffuse scenes lit by
area lights; samplers, geometry and lights are its sibling modules.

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
  light; in the enclosure no intersection after the camera ray (a
  cosine-distributed direction from a point of a sphere points at a point
  uniform on it, so the next vertex is sampled as that point: chord mode),
  and there no light-sampling geometry and no densities either: between two
  points of the sphere G / p_l and a BSDF hit's ratio p_l / (q p_b) are
  constants, so only q varies (lean chord mode; light points take their
  uniforms from a stream of their own, so none are drawn there and the main
  stream stays the plain computation's); no camera ray through a pixel whose
  every ray leaves the scene (its samples are 0: ``dark`` pixels, which
  ``render_sums`` skips);
  with grey albedos and one light colour, or one tinted plane under lights
  of one colour (``nc = 1``), throughput and radiance are one row each and
  the colour of each path's class is applied to the per-pixel sums
  at the end.

It draws random numbers in its own order, so its images differ from the
general loop's sample by sample; they agree in distribution, which
``tests/estimators/fast/test_kernel.py`` checks (one- and two-sample tests against the
closed forms and the general loop, and the deliberate faults caught here too).
"""
from __future__ import annotations

import numpy as np

from .. import sampling as S
from ..compiled import Compiled, light_selection
from ..config import EDGE_FAULTS
from ..config import EstimatorConfig
from ..film import scene_dark_pixels
from ..precision import precision
from ..tracer import hard_depth
from .geometry import Geometry
from .lights import LightSampler
from .rows import dot
from .sampling import Sampler

__all__ = ["FastTracer", "ineligible"]


def ineligible(C: Compiled, cfg: EstimatorConfig) -> str | None:
    """Why this kernel cannot render (C, cfg), or None if it can. Every fault of
    ``config.FAULTS`` is implemented here (``no-env-weight`` has nothing to act on: the
    class has no environment); the edge faults (``config.EDGE_FAULTS``) live in the general loop."""
    if cfg.fault in EDGE_FAULTS:
        return f"the edge fault {cfg.fault!r} is planted in the general loop only"
    if C.env is not None:
        return "the scene has an environment light"
    for lt in C.lights:
        if lt.kind not in ("sphere", "rectangle", "disk"):
            return f"the scene has a {lt.kind} light (the kernel handles area lights only)"
    for comps in C.obj_material:
        if comps and (len(comps) != 1 or comps[0].kind != "lambertian" or comps[0].weight != 1.0):
            return "a material is not plain Lambertian or black"
    return None


class FastTracer:
    """Renders a compiled diffuse / area-light scene with one estimator configuration."""

    def __init__(self, C: Compiled, cfg: EstimatorConfig, shortcuts: bool = True):
        """``shortcuts=False``: no colour classes and no chord mode (below), every channel
        computed and every ray traced: the same samples to rounding, which the tests pin."""
        why = ineligible(C, cfg)
        if why:
            raise ValueError(f"the fast kernel cannot render this scene: {why}")
        self.C, self.cfg = C, cfg
        prec = precision(cfg.dtype, C.scene_radius, C.scale)
        dt = self.dt = prec.dt
        self.eps = prec.eps
        self.truncated = 0
        self.hard_depth = hard_depth(C, cfg)
        n_obj = len(C.obj_material)
        self.albedo = np.zeros((n_obj, 3))
        for k, comps in enumerate(C.obj_material):
            if comps:
                self.albedo[k] = comps[0].rgb
        self.black = ~np.any(self.albedo > 0, axis=1)
        self.emit = C.obj_emit.copy()
        # colour factorisation: where the radiance of every path is a scalar times one of a few
        # colours (its class), throughput and radiance are one row each instead of three, and
        # the classes' colours are applied to the per-pixel sums at the end (``palette``):
        # - grey albedos and every light the same colour: one class, that colour;
        # - every light the same colour and one surface of one tint that is flat, not emissive and
        #   the only one with an albedo (a plane lit by black lights): a path holds at most one
        #   vertex on it (it cannot see itself, and every other hit ends the path), so a path whose
        #   camera ray hits the surface has radiance (scalar) x light colour x tint, and any other
        #   path (a camera ray on a light, which ends there) the light colour alone: two classes,
        #   told apart by the camera ray's hit (``path_class``).
        #   The surface's albedo in the kernel is its largest channel (so every rule of
        #   q, which reads the largest channel of the throughput, sees the same number), and the
        #   tint is the albedo divided by it.
        self.palette = None
        self.tinted = -1                        # the tinted surface's object, if two classes
        grey = np.all(self.albedo == self.albedo[:, :1], axis=1)
        lit = C.obj_light >= 0
        if shortcuts and C.specialised and lit.any() and self.emit[lit][0].max() > 0:
            col = self.emit[lit][0]
            k = self.emit[:, np.argmax(col)] / col.max()
            if np.all(self.emit == k[:, None] * col[None, :]):
                coloured = np.flatnonzero(~self.black)
                if grey.all():
                    self.palette = col[None, :]
                    self.albedo, self.emit = self.albedo[:, :1], k[:, None]
                elif (coloured.size == 1 and (coloured[0] in C.rect_obj or coloured[0] in C.disk_obj)
                      and C.obj_light[coloured[0]] < 0 and not self.emit[coloured[0]].any()):
                    t = int(coloured[0])
                    amax = self.albedo[t].max()
                    self.palette = np.stack([col, col * (self.albedo[t] / amax)])
                    self.tinted = t
                    self.albedo, self.emit = self.albedo.max(axis=1, keepdims=True), k[:, None]
        self.nc = 1 if self.palette is not None else 3
        self.path_class = None
        self.emit = self.emit.astype(dt)
        # per object: albedo as a (nc, 1) column, its largest channel (the weight rule's q and
        # the throughput bound) and the albedo rule's q; looked up every bounce
        self.alb_col = [self.albedo[k].astype(dt)[:, None] for k in range(n_obj)]
        self.amax = self.albedo.max(axis=1).astype(dt)
        self.alb_q = np.minimum(self.albedo.max(axis=1), 1.0)
        self.sampler = Sampler(dt, cfg.force_u)
        self.geometry = Geometry(C, dt, prec.shrink)
        self.pmf, self.select = light_selection(C, cfg.light_pick)
        self.obj_light = C.obj_light
        self.lights = LightSampler(C, cfg, self.sampler, self.pmf, self.geometry.enclosure)
        # chord mode: in the enclosure, the cosine-distributed direction about the inward normal n
        # at a vertex p, normalize(n + s) for s uniform on the unit sphere, points at y = c + R s,
        # because y - p = R (s + n) (p = c - R n); so the next vertex is y, at distance
        # t = |y - p|, and its cosine is t / 2R. The pool holds that next vertex in the direction
        # rows and t in a row of its own, and the next bounce needs no intersection, hit point or
        # normal: the same estimator with the same random numbers, with less arithmetic.
        self.chord = bool(shortcuts and self.geometry.enclosure and cfg.direction == "brdf"
                          and not self.lights.any_cone)
        self._sphere = self.geometry.shapes[0] if self.chord else None      # the enclosure
        self._half_inv_r = 0.5 / self._sphere.r if self.chord else None     # cos = t / 2R
        # lean chord mode: the MIS ratio of a BSDF hit in the enclosure, p_l / (q p_b), is K / q with
        # the constant K below (p_l = t^2 pick / (A cos_y), p_b = cos_i / pi, cos_y = cos_i = t / 2R:
        # the distance cancels), so the pool's pdf row holds q alone (1 without roulette in the
        # weights; inf for camera rays) and the chord's length and cosine are not computed. The
        # cosine-as-uniform fault weights each direction by its cosine, and keeps them.
        self.lean = self.chord and cfg.fault != "cosine-as-uniform"
        # chord mode's light sampling is a constant (``_nee``; the no-cos fault's is not)
        self.nee_const = self.chord and cfg.fault != "no-cos"
        if self.lean:
            pick = float(self.pmf[0]) if cfg.fault != "mis-ignores-pick" else 1.0
            self._chord_k = pick * 4.0 * np.pi * self._sphere.r ** 2 / C.lights[0].area if C.n_lights else None
        # chord mode's G / p_l of light sampling by area, without the pick: A / (4 R^2) (``_nee``)
        self._chord_g = C.lights[0].area / (4.0 * self._sphere.r ** 2) if self.chord and C.n_lights else None
        self.n_obj = n_obj
        # pixels whose every ray leaves the scene: with no environment light (none in this class)
        # their samples are 0, and ``render_sums`` traces none of them (None: no such pixel)
        self.dark = scene_dark_pixels(C) if shortcuts else None

    @property
    def shortcuts(self) -> tuple[str, ...]:
        """The shortcuts this scene and configuration take (the module docstring): ``classes``
        (one radiance row per colour class), ``chord`` (the enclosure's next vertex sampled as a
        point of the sphere), ``constant light terms`` (there G / p_l and the MIS ratio of a
        BSDF hit are constants: no light-sampling geometry, no densities), ``dark pixels`` (pixels
        whose every ray leaves the scene are not traced: their samples are 0)."""
        return tuple(name for name, on in (("classes", self.palette is not None), ("chord", self.chord),
                                           ("constant light terms", self.lean and self.nee_const),
                                           ("dark pixels", self.dark is not None)) if on)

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
        """Radiance of ``n_paths`` camera paths, in the kernel's dtype: (3, n_paths) channels,
        or with ``self.palette`` set one row (1, n_paths), to be multiplied by the colour of each
        path's class: ``palette[0]``, or with two classes ``palette[1]`` where ``path_class`` is
        1 (the camera ray hit the tinted surface) and ``palette[0]`` where it is 0.

        ``camera(a, b, rng, out)`` writes the unit directions (3, b - a) of paths a..b-1
        (all from the camera origin) into ``out`` and returns it. Paths are admitted ``cfg.chunk`` at a time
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
        # (the class as 0.0 or 1.0 in the kernel's dtype: render_sums multiplies by it, and a float
        # product is 1.6x faster than one with a bool array, which is cast element by element)
        self.path_class = np.zeros(n_paths, dt) if self.tinted >= 0 else None
        origin = np.asarray(self.C.scene.camera.origin, dt)[:, None]
        cap = cfg.chunk
        # state rows: 0-2 origin, 3-5 direction, then nc rows throughput, nc rows
        # radiance, the pdf (x q) of the sampled direction (inf: camera ray), vertices so far
        rows = 8 + 2 * nc + self.chord           # (chord mode: the distance to the next vertex)
        self._st = np.empty((rows, 0), dt)
        self._idx = np.empty(0, np.int64)
        self._live, self._n_live = None, 0
        self._from = None           # a flat object every live ray starts on, if any
        self._lrng = None           # the light points' generator (``_light_stream``)
        self._dmin = self._dmax = 0
        self._fresh = False         # the pool holds camera rays (the bounce after an admission)
        nxt = 0
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            while True:
                if nxt < n_paths and self._n_live <= cap // 16:
                    self._compact()
                    k = min(cap, n_paths - nxt)
                    # the pool's live paths first, then the new ones, written in place (a
                    # concatenation would copy the new block once more)
                    m = self._n_live
                    st = np.empty((rows, m + k), dt)
                    idx = np.empty(m + k, np.int64)
                    if m:
                        st[:, :m] = self._st
                        idx[:m] = self._idx
                    new = st[:, m:]
                    new[0:3] = origin
                    d = camera(nxt, nxt + k, rng, out=new[3:6])
                    if self.chord:
                        # camera rays in chord form: their hit y (the far root from inside) and t
                        t = self.geometry.intersect(origin, d, 0.0).t
                        d *= t
                        d += origin
                        new[8 + 2 * nc] = t
                    new[6:6 + nc] = 1.0
                    new[6 + nc:6 + 2 * nc] = 0.0
                    new[6 + 2 * nc] = np.inf
                    new[7 + 2 * nc] = 0.0
                    idx[m:] = np.arange(nxt, nxt + k)
                    self._st, self._idx = st, idx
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
        out, self._out, self._st, self._idx, self._lrng = self._out, None, None, None, None
        return out

    def _light_stream(self, rng):
        """The generator of light points' uniforms for the paths of ``run``'s ``rng``: spawned
        from it once (its seed sequence's next child), so it depends on nothing but that seed."""
        if self._lrng is None:
            self._lrng = rng.spawn(1)[0]
        return self._lrng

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
        if self.chord:
            # the vertex was found by the last bounce (or the admission): it becomes the origin
            t = st[8 + 2 * nc]
            o[...] = d
            p, obj, one, k0 = o, None, True, 0
            # its cosine is t / 2R. (For camera rays that is not their cosine, the camera being
            # off the sphere; they take it only where it cannot matter: the front test, true for
            # every ray from inside, and the MIS ratio p_l / p_b, 0 for them with p_b = inf.)
            # Lean chord mode needs neither (None: every hit is a front one, the ratio is K / q).
            cos_o = None if self.lean else t * self._half_inv_r
            # chord sampling and the constant light terms (``_nee``) use no normal; light sampling
            # that computes its terms (the no-cos fault's) does
            ng = None if self.nee_const else self.geometry.normals(None, p, 0)
            all_front = self._emission(0, o, t, cos_o, pb, beta, L, cams, only_cams)
        elif only_cams:
            # a fresh pool: every ray starts at the camera, so origin terms are constants
            t, obj, b_enc = self.geometry.intersect(o[:, :1], d, 0.0)
        else:
            teps = self.eps if not cams else np.where(camera_rays, 0.0, self.eps).astype(dt)
            t, obj, b_enc = self.geometry.intersect(o, d, teps, skip=self._from, on_enclosure=not cams)
        if cams and self.tinted >= 0:
            # the path's class: whether its camera ray hits the tinted surface
            if only_cams:           # a fresh pool is paths i0 .. i0 + n - 1
                np.equal(obj, self.tinted, out=self.path_class[self._idx[0]:self._idx[0] + n])
            else:
                self.path_class[self._idx[camera_rays & (obj == self.tinted)]] = 1.0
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
        if not self.chord:
            one = obj is None or bool((obj == obj[0]).all())
            k0 = 0 if obj is None else int(obj[0])
            if self.lights.any_cone:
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
                ng = self.geometry.normals(None, p, k0)
                if obj is None:
                    # inward sphere: n = -(p - c) / R and (p - c).d = (o - c).d + t
                    cos_o = b_enc
                    cos_o += t
                    cos_o *= 1.0 / self.geometry.shapes[0].r
                else:
                    cos_o = np.negative(dot(ng, d, np.empty(n, dt)))
                all_front = self._emission(k0, o, t, cos_o, pb, beta, L, cams, only_cams)
            else:
                all_front = None
                self._emission_some(obj, o, d, t, p, pb, beta, L, cams, only_cams)
        depth += 1
        self._dmin += 1
        self._dmax += 1
        # ---- paths at the depth limit, and paths on black surfaces, end here
        limit = self.hard_depth if cfg.max_depth is None else min(cfg.max_depth, self.hard_depth)
        at_limit = None
        if self._dmax >= limit:                  # (the pool's depth bounds skip the test otherwise)
            at_limit = depth >= limit
            if cfg.max_depth is None or cfg.max_depth > self.hard_depth:
                self.truncated += int((at_limit if self._live is None else at_limit & self._live).sum())
        if one and self.black[k0]:
            self._kill(np.ones(n, bool))
            return
        ends = at_limit if one else (self.black.take(obj) if at_limit is None else at_limit | self.black.take(obj))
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
            ng = self.geometry.normals(None if one else obj, p, k0)
            cos_o = np.negative(dot(ng, d, np.empty(n, dt)))
            all_front = None
        if one:
            alb, alb_q, amax = self.alb_col[k0], float(self.alb_q[k0]), self.amax[k0]
        else:
            alb = self.albedo[obj].T.astype(dt)
            alb_q = self.alb_q[obj].astype(dt)
            amax = self.amax[obj]
        # shading normal on the side of wo (nothing to turn where the emission test saw only fronts)
        if not all_front and not self.chord:       # (chord mode: every cosine is >= 0)
            back = cos_o < 0
            if back.any():
                if ng.shape[1] == 1:
                    ng = np.repeat(ng, n, axis=1)     # one flat object's normal column: a block to turn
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
        # uniforms: float32 ones for the direction; in the kernel's dtype for decisions, the
        # roulette and the light pick (in float64, 2^-53 steps: a survival probability rounded to
        # 2^-23 would bias 1/q by up to 1e-7); float32 ones for the light point, from a stream of
        # their own (``_light_stream``): chord mode, whose light terms are constants, draws none,
        # and its main stream stays the plain computation's
        n_dec = (rr_on is not None) + (explicit and self.select)
        us = self.sampler.uniform(rng, 2, n, single=True)
        ud = self.sampler.uniform(rng, n_dec, n) if n_dec else None
        # ---- next-event estimation
        if explicit:
            ul = None if self.nee_const else self.sampler.uniform(self._light_stream(rng), 2, n, single=True)
            self._nee(p, ng, beta, L, alb, amax, alb_q, bw, rr_on, q_brdf, ul,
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
        if self.chord:
            # the next vertex y = c + R s (y - p = R (s + n): the cosine-distributed direction),
            # in place of the direction; its distance t = |y - p| and cosine t / 2R
            sh = self._sphere
            y = self.sampler.unit_sphere(us[0], us[1], out=st[3:6])
            y *= sh.r
            if not sh.at0:
                y += sh.c
            if self.lean:
                # (y = p, s = -n with probability ~2^-46, is not tested for: the next bounce's
                # terms do not divide by the chord's length)
                good, wscal, pdf = None, None, None
            else:
                v = y - p
                t = dot(v, v, st[8 + 2 * nc])
                np.sqrt(t, out=t)
                cos_i = t * self._half_inv_r
                good = t > 0                              # (y = p: s = -n, probability ~2^-46)
                wscal = cos_i * 2.0 if fault == "cosine-as-uniform" else None
                pdf = cos_i
                pdf *= S.INV_PI
        elif brdf:
            s, cos_i, good = self.sampler.cosine_direction(us[0], us[1], ng, out=st[3:6])
            wscal = cos_i * 2.0 if fault == "cosine-as-uniform" else None   # weight = albedo * 2 cos
            pdf = cos_i
            pdf *= S.INV_PI                           # (in place: cos_i is not needed again)
        else:
            s = self.sampler.unit_sphere(us[0], us[1], out=st[3:6])
            cos_i = dot(s, ng, np.empty(n, dt))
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
            if cfg.mis_rr and pdf is not None:
                pdf *= q
        if pdf is None:                               # lean chord mode: q alone
            st[6 + 2 * nc] = q if (q is not None and cfg.mis_rr) else 1.0
        else:
            st[6 + 2 * nc] = pdf
        if good is not None and not good.all():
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
        if cos_o is None:                           # lean chord mode: hits from inside
            front, all_front = True, True
        else:
            front = cos_o > 0
            all_front = bool(front.all())
        w = None if all_front else front.astype(self.dt)
        if only_cams:
            pass                                    # camera rays count emission in full
        elif emission == "explicit":
            w = ~np.isfinite(pb) & front
        elif emission == "mis":
            # back-facing hits (cos_o <= 0) get weight 0 from ``front`` below
            if cos_o is None:
                r = np.divide(self._chord_k, pb)    # the pdf row holds q (``lean``)
            else:
                r = self.lights.pdf_at_hit(li, o, t, cos_o)
                r /= pb                             # camera rays: pb = inf, weight 1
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

    def _emission_some(self, obj, o, d, t, p, pb, beta, L, cams, only_cams=False):
        """Emission for rays that hit several objects: only the paths that hit a light are touched.
        Camera rays alone (``only_cams``) count it in full, as ``_emission``'s do (their MIS ratio
        is p_l / inf = 0)."""
        emission = self.cfg.emission
        if emission == "explicit" and not cams:
            return
        li_hit = self.obj_light.take(obj)
        lit = li_hit >= 0
        if self._live is not None:
            lit &= self._live
        if emission == "explicit":
            lit &= ~np.isfinite(pb)
        sel = np.flatnonzero(lit)
        if sel.size == 0:
            return
        ps, ds = p.take(sel, axis=1), d.take(sel, axis=1)     # (take: 4x faster than p[:, sel])
        ng = self.geometry.normals(obj.take(sel), ps, 0)
        cos_o = -(ng[0] * ds[0] + ng[1] * ds[1] + ng[2] * ds[2])
        contrib = beta.take(sel, axis=1) * self.emit.take(obj.take(sel), axis=0).T
        w = (cos_o > 0).astype(self.dt)
        if emission == "mis" and not only_cams:
            lis = li_hit[sel]
            for li in np.unique(lis):
                s2 = np.flatnonzero(lis == li)
                g = sel[s2]
                r = self.lights.pdf_at_hit(int(li), o[:, g], t[g], cos_o[s2])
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
            Ld = self.lights.light_data[li]
            scale = 1.0 / float(self.pmf[li])
            if cfg.fault == "light-pdf-x2":
                scale *= 0.5
            if self.nee_const:
                # chord mode: p and the light point y both lie on the enclosing sphere (the one
                # light), p = c + R s_p and y = c + R s, so with w = s.s_p the terms below are
                # n.v = cos_y |v| = R (1 - w) and |v|^2 = 2 R^2 (1 - w): G = A / (4 R^2) for every y
                # (0 only at y = p, probability ~2^-46), and the MIS ratio r = q G / pi is q times a
                # constant. No light point is drawn (its stream is its own: the main stream stays
                # that of the plain computation, which tests/estimators/fast pins path by path).
                g0 = self._chord_g * scale
                col = sub(alb) * (self.emit[C.lights[li].obj][:, None] * S.INV_PI)
                qq = sub(q_brdf) if (mis and cfg.mis_rr and rr_on is not None) else 1.0
                if not mis:
                    contrib = sub(beta) * (col * g0)
                elif np.ndim(qq) == 0:               # (one q: the weight is one number)
                    contrib = sub(beta) * (col * self._weight(float(qq * g0 * S.INV_PI), g0))
                else:
                    contrib = self._weight(qq * (g0 * S.INV_PI), sub(beta) * (col * g0))
                if g is None:
                    L += contrib
                else:
                    L[:, g] += contrib
                continue
            if brdf and not Ld.cone and cfg.fault != "no-cos":
                # area sampling with cosine BSDF sampling, without normalising wi: with
                # v = y - p, G = cos_i cos_y A / |v|^2 = (n.v)(n_y.v) A / |v|^4 (no square root)
                y, G, cyd, inv2 = self.lights.area_terms(Ld, pg, ngg, sub(u[0]), sub(u[1]))
                m = G.shape[0]
                np.maximum(G, 0.0, out=G)
                np.maximum(cyd, 0.0, out=cyd)
                G *= cyd
                G *= inv2
                G *= inv2
                G *= Ld.area * scale
            else:
                y, wi, inv_pl = self.lights.sample(Ld, pg, sub(u[0]), sub(u[1]))
                if scale != 1.0:
                    inv_pl *= scale
                m = wi.shape[1]
                cos_i = dot(wi, ngg, np.empty(m, dt))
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
            shapes = [] if C.visibility_certain else self.geometry.occluders(li, k0)
            if shapes:
                okk = np.flatnonzero(G > 0)
                o = pg[:, okk] + (ngg if ngg.shape[1] == 1 else ngg[:, okk]) * self.eps
                blocked = self.geometry.occluded(o, y[:, okk], shapes)
                G[okk[blocked]] = 0.0
            contrib = sub(beta) * (sub(alb) * (self.emit[C.lights[li].obj][:, None] * S.INV_PI))
            contrib *= G
            if g is None:
                L += contrib
            else:
                L[:, g] += contrib
