"""``RendererSpec``: which renderer, parsed once at the edge (CLI or API).

Written forms::

    reference:<variant>[?key=value&...]     the NumPy reference tracer (EstimatorConfig options)
    mitsuba[:<integrator>][?key=value&...]  Mitsuba 3 (variant, max_depth, rr_depth, ...)
    cycles[?key=value&...]                  Blender Cycles through bpy (harness.renderers.cycles)
    cmd:<template>                          an external command writing an EXR
    python:<module>:<function>              a Python callable

The spec's ``text`` is its identity: it names cases, keys their seeds and is
stored with a run. Options of a ``cmd:`` renderer that are not part of its
template (scene file format, time limit, display name) travel in the spec's
fields, never through the environment. Every adapter is built from a spec
(:func:`harness.renderers.make_renderer`).
"""
from __future__ import annotations

import math
import os
import shlex
from dataclasses import dataclass, replace
from urllib.parse import parse_qsl

from .errors import FurnaceError

__all__ = ["RendererSpec", "KINDS", "SCENE_FORMATS", "typed", "VARIATION_FIELDS", "VARIATION_DEFAULTS"]

KINDS = ("reference", "mitsuba", "cmd", "python", "cycles")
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
        'reference' / 'mitsuba' / 'cmd' / 'python'; the variant, integrator, command template
        or 'module:function'; ``key=value`` options in written order (values as strings).
    text
        the spec as written, canonical: the identity of the renderer in case names, seeds and
        run records.
    display
        a short name for tables (``--name``; derived when not given).
    independent_pixels
        whether the renderer guarantees that pixels are independent (box filter): the per-pixel
        tests may be combined. True for ours and Mitsuba (exported with a box filter); a
        ``cmd:`` or ``python:`` renderer must declare it.
    parallel
        whether batches may render in parallel processes (ours and Python callables; Mitsuba's
        LLVM backend and external commands thread by themselves).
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
        if text.startswith("cmd:"):
            kind, name, opts = "cmd", text[4:], ()
        else:
            head, _, query = text.partition("?")
            kind, _, name = head.partition(":")
            try:
                opts = tuple(parse_qsl(query, strict_parsing=True)) if query else ()
            except ValueError:
                raise FurnaceError(f"renderer options {query!r} are not key=value pairs joined by '&'") from None
        if kind not in KINDS:
            raise FurnaceError(f"unknown renderer kind {kind!r} in {text!r}; use reference:, mitsuba, cycles, cmd: or "
                               "python:")
        if kind == "reference":
            name = name or "mis-power"
        elif kind == "mitsuba":
            name = name or "path"
        elif kind == "cmd":
            _check_template(name)
        elif kind == "python":
            mod, _, fn = name.rpartition(":")
            if not mod or not fn:
                raise FurnaceError(f"python renderer spec must be python:<module>:<function>, got {text!r}")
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
        pf = _pixel_filter(pixel_filter, kind, independent_pixels)
        independent = kind in ("reference", "mitsuba", "cycles") if independent_pixels is None else bool(independent_pixels)
        independent = independent and not pf.wider_than_a_pixel
        spec = cls(kind, name, opts, text, display or "", independent, kind in ("reference", "python"),
                   scene_format or "mitsuba-xml", float(timeout) if timeout is not None else 600.0, float(g),
                   pixel_filter=pf.text)
        return replace(spec, display=display or spec._derived_display())

    def with_options(self, **opts) -> "RendererSpec":
        """The same renderer with options added (in order; None values dropped); ``text`` follows."""
        extra = tuple((k, str(v)) for k, v in opts.items() if v is not None)
        if not extra:
            return self
        if self.kind == "cmd":
            raise FurnaceError("a cmd: renderer takes no key=value options; put them in its template")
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
        if bad or self.kind not in ("cmd", "python"):
            raise FurnaceError(f"variation {bad or list(fields)} applies to cmd: and python: renderers, with fields "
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
        """The spec as shown in case names: the reference tracer's variant without its prefix."""
        return self.text.removeprefix("reference:")

    def config(self):
        """The EstimatorConfig of a reference-tracer spec (options applied), else None.
        A bad variant or option raises FurnaceError."""
        if self.kind != "reference":
            return None
        from estimators import ConfigError, UnknownVariantError, get_variant
        try:
            return get_variant(self.name).replace(**self.typed_options()) if self.options else get_variant(self.name)
        except (UnknownVariantError, ConfigError) as e:
            raise FurnaceError(str(e)) from None
        except TypeError as e:
            raise FurnaceError(f"bad reference renderer option in {self.text!r}: {e}") from None

    def _derived_display(self) -> str:
        if self.kind == "cmd":
            words = shlex.split(self.name)
            prog = next((os.path.basename(w) for w in words if not w.startswith("-")), "cmd")
            return f"cmd:{prog}"
        if self.kind == "python":
            return f"python:{self.name.rpartition(':')[2]}"
        return self.label


def _pixel_filter(text, kind: str, independent_pixels):
    from analytic_scenes.filters import FilterError, parse_filter
    try:
        pf = parse_filter("box" if text is None else text)
    except FilterError as e:
        raise FurnaceError(str(e)) from None
    if pf.text != "box" and kind == "reference":
        raise FurnaceError("the reference tracer measures pixels with a box (or pixel=center): it takes no "
                           f"--pixel-filter, got {pf.text}")
    if pf.wider_than_a_pixel and independent_pixels:
        raise FurnaceError(f"a {pf.text} filter spreads each sample over several pixels: its pixels are not "
                           "independent (drop --independent-pixels)")
    return pf


VARIATION_FIELDS = ("max_depth", "technique", "light_pick", "roulette")
"""What furnace diagnose may vary in a cmd: or python: renderer that takes it: ``max_depth`` (vertices
of a path; -1 outside a diagnosis: unbounded), ``technique`` (bsdf, light or mis), ``light_pick``
(uniform, power or all), ``roulette`` (on or off); outside a diagnosis the last three are 'default'."""
VARIATION_DEFAULTS = {"max_depth": "-1", "technique": "default", "light_pick": "default", "roulette": "default"}

FIELDS = ("scene", "spp", "seed", "width", "height", "output") + VARIATION_FIELDS


def _check_template(template: str) -> None:
    if not template.strip():
        raise FurnaceError("cmd: renderer needs a command template, e.g. 'cmd:myrender {scene} -o {output}'")
    try:
        shlex.split(template)
        template.format(**{f: "x" for f in FIELDS})
    except (ValueError, KeyError, IndexError) as e:
        raise FurnaceError(f"bad cmd template {template!r}: {e} (fields: {', '.join(FIELDS)})") from None
    if "{output}" not in template:
        raise FurnaceError("cmd template must contain {output}: the EXR path the command writes")
