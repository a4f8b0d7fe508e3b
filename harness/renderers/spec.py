"""``RendererSpec``: which renderer, parsed once at the edge (CLI or API).

A spec is written ``kind[:name][?key=value&...]``; each kind's adapter
(:mod:`harness.renderers.registry`) says its written form, its default name,
how a name is checked, whether it takes options, and how it is displayed::

    reference:<variant>[?key=value&...]     the NumPy reference tracer (EstimatorConfig options)
    mitsuba[:<integrator>][?key=value&...]  Mitsuba 3 (variant, max_depth, rr_depth, ...)
    cycles[?key=value&...]                  Blender Cycles through bpy
    cmd:<template>                          an external command writing an EXR
    python:<module>:<function>              a Python callable

``furnace --help`` and :data:`harness.renderers.registry.ADAPTERS` list every kind.
The spec's ``text`` is its identity: it names cases, keys their seeds and is
stored with a run. Options of a ``cmd:`` renderer that are not part of its
template (scene file format, time limit, display name) travel in the spec's
fields, never through the environment. Every adapter is built from a spec
(:func:`harness.renderers.make_renderer`), and ``spec.adapter`` is its kind's
declaration of what it can do.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from urllib.parse import parse_qsl

from ..errors import FurnaceError
from .base import VARIATION_DEFAULTS, VARIATION_FIELDS
from .registry import ADAPTERS

__all__ = ["RendererSpec", "SCENE_FORMATS", "typed", "VARIATION_FIELDS", "VARIATION_DEFAULTS"]

SCENE_FORMATS = ("mitsuba-xml", "json")


def typed(v: str):
    """An option value as written ('8', '0.5', 'true', 'none', 'float32') -> int, float, bool, None or str."""
    for conv in (int, float):
        try:
            return conv(v)
        except ValueError:
            pass
    return {"true": True, "false": False, "none": None}.get(v.lower(), v)


@dataclass(frozen=True)
class RendererSpec:
    """A parsed renderer spec.

    kind, name, options
        a kind of :data:`~harness.renderers.registry.ADAPTERS` (``reference``, ``mitsuba``,
        ``cycles``, ``cmd``, ``python``); the variant, integrator, command template or
        'module:function'; ``key=value`` options in written order (values as strings).
    text
        the spec as written, canonical: the identity of the renderer in case names, seeds and
        run records.
    display
        a short name for tables (``--name``; derived when not given).
    independent_pixels
        whether the renderer's pixels are independent (box filter): the per-pixel tests may be
        combined. The adapter's ``Capabilities.independent_pixels`` (ours, Mitsuba, Cycles), or
        declared (a ``cmd:`` or ``python:`` renderer), and never with a filter wider than a pixel.
    parallel
        whether batches may render in parallel processes (``Capabilities.parallel``).
    scene_format, timeout
        ``cmd:`` only: the scene file handed to the command, and seconds per render before it
        counts as hung.
    pixel_filter
        how the renderer filters pixels (:mod:`analytic_scenes.filters`: ``box``, ``gaussian:0.5``,
        ``blackman-harris:1.5``, ``mitchell:0.333,0.333``, ...; canonical form): the references are
        the filter-weighted pixel measurement, and a filter wider than a pixel makes pixels
        dependent. Mitsuba and a ``cmd:`` renderer given Mitsuba XML get it in the scene file.
    variation
        ``furnace diagnose``'s variation of a ``cmd:`` or ``python:`` renderer: (field, value) pairs
        among :data:`VARIATION_FIELDS` handed to the command's template fields or the function's
        keyword arguments (``with_variation``; the spec's text says them, so each variation is its
        own case).
    handle
        a Python object handed to the API (``harness.validate``): its key in the registry of
        :mod:`harness.renderers.callable` (0: none). Such a renderer lives in this process only, so
        its batches render here, one after another (or travel pickled to a Dask worker).
    gain
        a test aid: every image the renderer returns is multiplied by it (a planted bias of
        gain - 1, to measure the checks' power without writing a renderer). Written as the option
        ``gain=G`` of a ``reference:`` or ``mitsuba`` spec, or ``--planted-gain`` on the command line.
    """

    kind: str
    name: str
    options: tuple = ()
    text: str = ""
    display: str = ""
    independent_pixels: bool = False
    parallel: bool = False
    scene_format: str = "mitsuba-xml"
    timeout: float = 600.0
    gain: float = 1.0
    handle: int = 0
    pixel_filter: str = "box"
    variation: tuple = ()

    # ------------------------------------------------------------ parsing
    @classmethod
    def parse(cls, text: str, *, display: str | None = None, independent_pixels: bool | None = None,
              scene_format: str | None = None, timeout: float | None = None, gain: float | None = None,
              pixel_filter: str | None = None) -> "RendererSpec":
        """Parses a written spec; a malformed one raises FurnaceError naming the problem."""
        if isinstance(text, RendererSpec):
            return text
        if not isinstance(text, str) or not text:
            raise FurnaceError(f"renderer spec must be a non-empty string, got {text!r}")
        raw = next((a for a in ADAPTERS.values() if a.raw and text.startswith(a.kind + ":")), None)
        if raw is not None:
            kind, name, opts = raw.kind, text[len(raw.kind) + 1:], ()
        else:
            head, _, query = text.partition("?")
            kind, _, name = head.partition(":")
            try:
                opts = tuple(parse_qsl(query, strict_parsing=True)) if query else ()
            except ValueError:
                raise FurnaceError(f"renderer options {query!r} are not key=value pairs joined by '&'") from None
        adapter = ADAPTERS.get(kind)
        if adapter is None:
            kinds = [a.usage for a in ADAPTERS.values()]
            raise FurnaceError(f"unknown renderer kind {kind!r} in {text!r}; use {', '.join(kinds[:-1])} or "
                               f"{kinds[-1]}")
        name = name or adapter.default_name()
        adapter.check_name(name, text)
        if scene_format is not None and scene_format not in SCENE_FORMATS:
            raise FurnaceError(f"scene format must be one of {', '.join(SCENE_FORMATS)}, got {scene_format!r}")
        if timeout is not None and not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise FurnaceError(f"timeout must be a number of seconds > 0, got {timeout!r}")
        planted = [v for k, v in opts if k == "gain"]
        opts = tuple((k, v) for k, v in opts if k != "gain")
        g = float(typed(planted[-1])) if planted and isinstance(typed(planted[-1]), (int, float)) else \
            (math.nan if planted else (1.0 if gain is None else gain))
        if not (isinstance(g, (int, float)) and math.isfinite(g) and g > 0):
            raise FurnaceError(f"gain must be a number > 0, got {planted[-1] if planted else gain!r}")
        pf = _pixel_filter(pixel_filter, adapter, independent_pixels)
        caps = adapter.capabilities
        independent = bool(caps.independent_pixels) if independent_pixels is None else bool(independent_pixels)
        independent = independent and not pf.wider_than_a_pixel
        spec = cls(kind, name, opts, text, display or "", independent, caps.parallel,
                   scene_format or "mitsuba-xml", float(timeout) if timeout is not None else 600.0, float(g),
                   pixel_filter=pf.text)
        return replace(spec, display=display or spec._derived_display())

    def with_options(self, **opts) -> "RendererSpec":
        """The same renderer with options added (in order; None values dropped); ``text`` follows."""
        extra = tuple((k, str(v)) for k, v in opts.items() if v is not None)
        if not extra:
            return self
        if not self.adapter.capabilities.options:
            raise FurnaceError(f"a {self.kind}: renderer takes no key=value options; put them in its template")
        options = self.options + extra
        written = options + ((("gain", repr(self.gain)),) if self.gain != 1.0 else ())
        head = f"{self.kind}:{self.name}" if self.name else self.kind
        text = f"{head}?" + "&".join(f"{k}={v}" for k, v in written)
        out = replace(self, options=options, text=text)
        # a display the spec derived follows its options; one given (--name) stays
        return replace(out, display=out._derived_display() if self.display == self._derived_display() else self.display)

    def with_variation(self, **fields) -> "RendererSpec":
        """The same ``cmd:`` / ``python:`` renderer told ``fields`` (max_depth, technique,
        light_pick, roulette) by furnace diagnose."""
        bad = [k for k in fields if k not in VARIATION_FIELDS]
        if bad or not self.adapter.capabilities.variation:
            takers = " and ".join(a.usage for a in ADAPTERS.values() if a.capabilities.variation)
            raise FurnaceError(f"variation {bad or list(fields)} applies to {takers} renderers, with fields "
                               f"{', '.join(VARIATION_FIELDS)}")
        var = tuple(sorted({**dict(self.variation), **{k: str(v) for k, v in fields.items()}}.items()))
        base = self.text.split(" [", 1)[0]
        text = base + " [" + ", ".join(f"{k}={v}" for k, v in var) + "]"
        return replace(self, variation=var, text=text, display=self.display)

    # ------------------------------------------------------------ reading
    def option(self, key: str, default=None):
        """An option's typed value (the last one given), or ``default``."""
        val = default
        for k, v in self.options:
            if k == key:
                val = typed(v)
        return val

    def typed_options(self) -> dict:
        # ('none' is a value of its own for the roulette rule, rr=none, not None)
        return {k: (v if k == "rr" and v.lower() == "none" else typed(v)) for k, v in self.options}

    @property
    def label(self) -> str:
        """The spec as shown in case names (our tracer's variant without its kind)."""
        return self.adapter.label(self)

    @property
    def adapter(self):
        """The kind's declaration: what the renderer can do (:class:`~harness.renderers.base.Adapter`)."""
        return ADAPTERS[self.kind]

    def config(self):
        """The EstimatorConfig of a spec of our tracer (options applied), else None. A bad variant
        or option raises FurnaceError."""
        return self.adapter.estimator_config(self)

    def respec(self, text: str, **kw) -> "RendererSpec":
        """Another spec, parsed from ``text`` with :meth:`parse`'s keywords (an adapter's variation
        of itself)."""
        return type(self).parse(text, **kw)

    def _derived_display(self) -> str:
        return self.adapter.display(self)


def _pixel_filter(text, adapter, independent_pixels):
    from analytic_scenes.filters import FilterError, parse_filter
    try:
        pf = parse_filter("box" if text is None else text)
    except FilterError as e:
        raise FurnaceError(str(e)) from None
    adapter.check_pixel_filter(pf)
    if pf.wider_than_a_pixel and independent_pixels:
        raise FurnaceError(f"a {pf.text} filter spreads each sample over several pixels: its pixels are not "
                           "independent (drop --independent-pixels)")
    return pf
