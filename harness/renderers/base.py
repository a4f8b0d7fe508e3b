"""What every adapter shares: the protocol a renderer follows, what an adapter declares about
itself (:class:`Adapter` with its :class:`Capabilities`), the error a failing renderer raises,
and the check of an image a renderer returns.

An adapter module (``reference.py``, ``mitsuba.py``, ...) defines its renderer and one
``ADAPTER``, an :class:`Adapter` that says what the kind can do: what its batches carry,
whether its pixels are independent, whether it may run in parallel, whether a seed
reproduces it, the pixel filters it takes, the scenes it cannot express (skip rules with
reasons), how ``furnace diagnose`` varies it, its name and its options. The suite, the
planner, the verdict, the bench, diagnose and the API read that declaration through
``spec.adapter``; none of them compares a kind with a name.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..batch import Batch
from ..errors import EXIT_CODES, FurnaceError

__all__ = ["Renderer", "RendererError", "batch_from_image", "typed_option", "upper_choice", "mesh_segments",
           "Gained", "Adapter", "Capabilities", "Variation",
           "DiagnoseContext", "DEPTHS", "ROULETTE_DEPTH", "TECHNIQUES", "PICKS", "VARIATION_FIELDS",
           "VARIATION_DEFAULTS", "AXES_VARIED"]


class RendererError(FurnaceError):
    """A renderer failed (crashed, hung, wrote a bad image); one-line message."""

    def __init__(self, message: str):
        super().__init__(message, code=EXIT_CODES["fail"])


@runtime_checkable
class Renderer(Protocol):
    name: str

    def render(self, scene, spp: int, seed: int) -> Batch: ...


def typed_option(title: str, key: str, value, conv):
    """An adapter option of declared type ``conv`` (bool, int, float or str), converted; a
    one-line FurnaceError naming the renderer (``title``) and the option otherwise."""
    if conv is bool:
        if not isinstance(value, bool):
            raise FurnaceError(f"{title} option {key} must be true or false, got {value!r}")
        return value
    if conv in (int, float) and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise FurnaceError(f"{title} option {key} must be a number, got {value!r}")
    return conv(value)


def upper_choice(title: str, what: str, value, choices) -> str:
    """``value`` upper-cased if it is one of ``choices`` (a renderer's enumerated setting); a
    one-line FurnaceError listing them otherwise."""
    v = str(value).upper()
    if v not in choices:
        raise FurnaceError(f"{title} {what} must be one of {', '.join(choices)}, got {value!r}")
    return v


def mesh_segments(title: str, opts: dict, default: int) -> int:
    """The ``segments`` option of a renderer given the scene's triangles (popped from ``opts``):
    an even number of at least 8."""
    seg = opts.pop("segments", default)
    if seg < 8 or seg % 2:
        raise FurnaceError(f"{title} option segments must be an even number >= 8, got {seg!r}")
    return int(seg)


def batch_from_image(img, scene, spp, seed, seconds, name, meta: dict | None = None) -> Batch:
    """Validate a renderer's image: shape (H, W, 3) of the scene's camera (an alpha channel is
    dropped); NaN/Inf counted. ``meta``: what the adapter adds to the batch's record. An image of
    float32 or float16 values records the unit roundoff of its format (``meta["precision"]``: 2^-24,
    2^-11): a bias below what the format can represent is not evidence of one."""
    cam = scene.camera
    try:
        src = np.asarray(img)
        arr = np.asarray(src, dtype=np.float64)
    except (TypeError, ValueError):
        raise RendererError(f"{name} returned {type(img).__name__}, not an image array") from None
    precision = float(np.finfo(src.dtype).eps) / 2 if src.dtype in (np.float32, np.float16) else None
    if arr.ndim == 3 and arr.shape[2] == 4:
        arr = arr[..., :3]
    if arr.shape != (cam.height, cam.width, 3):
        raise RendererError(f"{name} returned an image of shape {arr.shape}; expected ({cam.height}, {cam.width}, 3)")
    bad = ~np.isfinite(arr)
    nonfinite = int(np.any(bad, axis=2).sum())
    return Batch(mean=arr, spp=spp, seed=seed, seconds=seconds, nonfinite=nonfinite,
                 meta={"renderer": name, "nonfinite_pixels": nonfinite, **({"precision": precision} if precision else {}),
                       **(meta or {})})


class Gained:
    """A renderer whose every image is multiplied by ``gain``: a planted relative bias of
    gain - 1 (a test aid for measuring the checks' power). Moments scale as gain^k."""

    def __init__(self, inner, gain: float):
        self.inner, self.gain = inner, float(gain)
        self.name = inner.name

    def render(self, scene, spp: int, seed: int) -> Batch:
        from dataclasses import replace
        b = self.inner.render(scene, spp, seed)
        g = self.gain
        return replace(b, mean=b.mean * g,
                       second_moment=None if b.second_moment is None else b.second_moment * g * g,
                       third_moment=None if b.third_moment is None else b.third_moment * g ** 3,
                       meta={**b.meta, "planted_gain": g})


# ------------------------------------------------------------------------------ declarations
@dataclass(frozen=True)
class Capabilities:
    """What a renderer kind can do, declared once in its adapter module.

    moments
        True: a batch carries per-sample moments (the mean, second and third moments of the
        samples of each pixel), so the planner reads the variance from samples; False: images
        only (pixel means), the variance comes from the spread of batch means, which needs more
        pilot batches and more main batches.
    audit
        every batch counts its non-finite, negative and absurdly large samples and says where
        the first of each was: judged per sample. Otherwise the pixel values of batch means are
        judged.
    independent_pixels
        True: each sample lands in its own pixel (guaranteed), so per-pixel tests combine; None:
        the user declares it (``--independent-pixels``).
    parallel
        batches may render in parallel processes (False: one after another; the renderer
        threads by itself).
    splittable
        one batch may be split across processes into parts whose merged moments are the
        batch's (the bench times ours so).
    reproducible
        "by construction": a seed fixes the image, and different seeds give independent ones
        (no probe, no seed check); "probed": furnace probes whether one of the run's batches,
        rendered again with its seed by two fresh adapters, agrees bit for bit, and checks that
        different seeds give different images.
    pixel_filters
        "box": the pixel is measured with a box (or at its centre) and no other filter can be
        asked for; "any": the renderer's filter is declared (``--pixel-filter``) and judged, and
        an error next to region boundaries hints at an undeclared one.
    cost
        "samples": the plan counts samples only (a seed gives the same plan on every run);
        "measured": a timing batch measures the overhead of a render call.
    theory
        furnace's theory knows the estimator: closed-form variances, exactness and variance
        orderings apply, and its run is ``furnace suite``'s.
    geometry
        "exact": spheres and disks as the analytic shapes; "triangles": as the triangles of
        :mod:`analytic_scenes.mesh` (a two-sample comparison needs a second renderer given the
        same ones).
    options
        its spec takes ``key=value`` options.
    variation
        it takes ``furnace diagnose``'s variation fields (:data:`VARIATION_FIELDS`) through a
        command's template or a function's keywords.
    """

    moments: bool = False
    audit: bool = False
    independent_pixels: bool | None = None
    parallel: bool = False
    splittable: bool = False
    reproducible: str = "probed"
    pixel_filters: str = "any"
    cost: str = "measured"
    theory: bool = False
    geometry: str = "exact"
    options: bool = True
    variation: bool = False


VARIATION_FIELDS = ("max_depth", "technique", "light_pick", "roulette")
"""What furnace diagnose may vary in a renderer that takes it (``Capabilities.variation``):
``max_depth`` (vertices of a path; -1 outside a diagnosis: unbounded), ``technique`` (bsdf, light
or mis), ``light_pick`` (uniform, power or all), ``roulette`` (on or off); outside a diagnosis the
last three are 'default'."""
VARIATION_DEFAULTS = {"max_depth": "-1", "technique": "default", "light_pick": "default", "roulette": "default"}

AXES_VARIED = ("depth", "technique", "roulette", "light-selection", "precision", "sampler", "engine")
"""The diagnose axes an adapter varies (:meth:`Adapter.vary`); the sample-count and region axes
are the same for every renderer."""
DEPTHS = (1, 2, 3, 4)
"""The depth axis's max_depth values (vertices of a path)."""
ROULETTE_DEPTH = 6
"""The roulette axis compares roulette on and off at this max_depth."""
TECHNIQUES = {"bsdf": "BSDF sampling alone", "light": "light sampling alone", "mis": "MIS of both"}
PICKS = {"uniform": "one picked uniformly", "power": "one picked by power", "all": "every light",
         "tree": "one picked by Cycles' light tree"}


@dataclass(frozen=True)
class DiagnoseContext:
    """What an adapter needs to know of the scene to vary a renderer: the scene; whether a closed
    form truncated at a path depth is known (``truncatable``); whether a lobe is a delta; how
    many lights it has."""
    scene: object
    truncatable: bool
    delta: bool
    lights: int


@dataclass(frozen=True)
class Variation:
    """One variation of a renderer for ``furnace diagnose``: its label in the diagnosis, the
    varied spec, the short name in its case's name, the axis value the conclusion reads, and the
    path depth whose truncated closed form judges it (None: the whole answer)."""
    label: str
    spec: object
    name: str
    value: object
    depth: int | None = None


class Adapter:
    """A renderer kind's declaration. Subclasses set the class attributes and override what
    differs from these defaults (a renderer that takes no option, varies nothing, expresses
    every scene, and reports images only)."""

    kind = ""
    """The spec's kind (``reference``, ``mitsuba``, ...)."""
    title = ""
    """How a message names it ("our tracer", "Mitsuba", "Cycles")."""
    written = ""
    """The spec's written form, e.g. ``mitsuba[:<integrator>][?key=value&...]``."""
    usage = ""
    """How the list of kinds names it (``reference:``, ``mitsuba``, ``cmd:``)."""
    raw = False
    """True: everything after ``kind:`` is the renderer's name as written (a command template,
    which may hold '?'), with no options."""
    capabilities = Capabilities()
    run_options = ()
    """The run options of a spec it honours (``timeout``, ``scene_format``); the command line
    refuses them for any other renderer."""

    # ------------------------------------------------------------------ the spec
    def default_name(self) -> str:
        return ""

    def check_name(self, name: str, text: str) -> None:
        """Refuse a malformed name (FurnaceError naming it)."""

    def label(self, spec) -> str:
        """The spec as case names show it."""
        return spec.text

    def group(self, spec) -> str:
        """The heading a report gathers this renderer's cases under."""
        return spec.text.split("?")[0]

    def display(self, spec) -> str:
        """The short name of a spec in tables and case names, where none was given."""
        return spec.label

    def check_pixel_filter(self, pf) -> None:
        """Refuse a pixel filter the renderer cannot take (FurnaceError)."""
        if self.capabilities.pixel_filters == "box" and pf.text != "box":
            raise FurnaceError(f"{self.title} measures pixels with a box: it takes no --pixel-filter, got {pf.text}")

    def make(self, spec) -> Renderer:
        """The renderer of a parsed spec; a bad option raises FurnaceError."""
        raise NotImplementedError

    def estimator_config(self, spec):
        """The EstimatorConfig the spec names (our tracer), else None."""
        return None

    def estimator_name(self, spec) -> str | None:
        """The estimator's name as the catalogue keys its closed-form variances, else None."""
        return None

    def theory_config(self, spec):
        """An EstimatorConfig with the renderer's path sampling and roulette, where known (its
        variance is then known to be finite, or not)."""
        return self.estimator_config(spec)

    # ------------------------------------------------------------------ what it can judge
    def expressible(self, scene, spec) -> str:
        """Why the renderer cannot be judged on ``scene`` before rendering ('' if it can): what
        its input cannot express, or an answer its integrator cannot reach."""
        return ""

    def estimator_skip(self, entry, scene, spec, checks) -> str:
        """Why the case's checks do not apply to this estimator on this scene ('' if they do):
        an estimator whose variance is infinite, a configuration that cannot render it."""
        return ""

    def default_checks(self, scene_name: str, spec) -> tuple:
        """The checks a case of this renderer runs by default."""
        return ("unbiased", "pixels")

    def triangles(self, spec) -> int | None:
        """Segments of the triangles it renders spheres and disks as (``geometry`` triangles)."""
        return None

    def on_triangles(self, spec, segments: int):
        """The same renderer given the triangles of ``segments`` segments instead of exact
        shapes (a second renderer of a two-sample comparison), or None if it cannot take them."""
        return None

    def answer(self, spec) -> str:
        """What the renderer draws of the answer: "all", or "indirect" -- the answer less the
        emission the camera sees directly (a light tracer that never connects an emitter's own
        points to the camera); its cases are judged against that part of the closed form."""
        return "all"

    def consistent(self, spec) -> str:
        """Why the renderer's estimator is consistent rather than unbiased (its bias vanishes as the
        samples grow: Metropolis, vertex merging, a shrinking clamp), or '' for an unbiased one."""
        return ""

    def with_tracer_options(self, spec, options: dict):
        """The spec with options of our tracer's configuration (a stress family forcing its
        uniforms), or None where the renderer has no such configuration."""
        return None

    # ------------------------------------------------------------------ furnace diagnose
    def vary(self, axis: str, spec, ctx: DiagnoseContext):
        """The variations of ``spec`` along a diagnose axis (:data:`AXES_VARIED`) as a list of
        :class:`Variation`, or a string: why the axis cannot be varied."""
        return _cannot(axis, spec, ctx)

    # ------------------------------------------------------------------ the command line
    def with_shorthands(self, spec, **given):
        """The spec with a command line's shorthands for this kind's options applied
        (``--integrator``, ``--emitter-samples`` ...; None: not given)."""
        named = [f"--{k.replace('_', '-')}" for k in ("integrator", "emitter_samples", "bsdf_samples") if given.get(k) is not None]
        if given.get("variant") is not None:
            named.append("--mitsuba-variant")
        if named:
            raise FurnaceError(f"{', '.join(named)} {'applies' if len(named) == 1 else 'apply'} to Mitsuba only")
        return spec

    def note(self, spec) -> str | None:
        """A line printed after a run of this renderer (which backend ran), or None."""
        return None

    environment_key = None
    """The key under which a bench records :meth:`environment` (None: it records nothing)."""

    def environment(self) -> dict | None:
        """What a bench records of the backend that ran this renderer (its variant), or None."""
        return None


def _cannot(axis: str, spec, ctx: DiagnoseContext) -> str:
    """Why an axis cannot be varied in a renderer that offers no such setting."""
    if axis == "depth":
        return f"{spec.display}: furnace cannot set its path depth (a {{max_depth}} field)"
    if axis == "technique":
        return f"{spec.display}: furnace cannot choose its sampling technique (a {{technique}} field)"
    if axis == "roulette":
        return "the renderer uses no Russian roulette furnace can switch (fields {roulette} and {max_depth})"
    if axis == "light-selection":
        if ctx.lights < 2:
            return "the scene has one light"
        return f"{spec.display}: furnace cannot choose how it picks a light (a {{light_pick}} field)"
    if axis == "precision":
        return f"{spec.display}: one precision"
    if axis == "sampler":
        return f"{spec.display}: furnace cannot choose its sample pattern"
    if axis == "engine":
        return f"{spec.display}: one rendering algorithm"
    raise FurnaceError(f"unknown diagnosis axis {axis!r}")


def vary_by_fields(axis: str, spec, ctx: DiagnoseContext, takes) -> list | str:
    """The variations of a renderer told the diagnosis fields (:data:`VARIATION_FIELDS`) it takes
    (``takes(field)``) through ``spec.with_variation``: a command's template fields, a
    function's keyword arguments."""
    def told(**fields):
        return spec.with_variation(**fields)
    if axis == "depth" and takes("max_depth"):
        return [Variation(f"max_depth {d}", told(max_depth=d), f"max_depth {d}", d, d) for d in DEPTHS]
    if axis == "technique" and takes("technique"):
        two = {"max_depth": 2} if ctx.truncatable and takes("max_depth") else {}
        at = " at max_depth 2" if two else ""
        return [Variation(TECHNIQUES[t] + at, told(technique=t, **two), TECHNIQUES[t], t, two.get("max_depth"))
                for t in ("bsdf", "light", "mis")]
    if axis == "roulette" and takes("roulette") and takes("max_depth"):
        d = ROULETTE_DEPTH
        return [Variation(f"Russian roulette at max_depth {d}", told(max_depth=d, roulette="on"),
                          f"RR on, max_depth {d}", "on", d),
                Variation(f"no Russian roulette at max_depth {d}", told(max_depth=d, roulette="off"),
                          f"RR off, max_depth {d}", "off", d)]
    if axis == "light-selection" and ctx.lights >= 2 and takes("light_pick"):
        return [Variation(f"lights: {PICKS[p]}", told(light_pick=p), f"lights {p}", p) for p in ("uniform", "power", "all")]
    return _cannot(axis, spec, ctx)
