"""Renderer adapters behind one protocol: ``render(scene, spp, seed) -> Batch``.

Each kind is one module here: its renderer and its ``ADAPTER``, the declaration of what it
can do (:mod:`.base`), listed in :mod:`.registry`: ``reference`` (our NumPy tracer),
``mitsuba``, ``cycles``, ``cmd`` (an external command writing an EXR), ``python`` (a
callable). Each renderer is built from a parsed :class:`~harness.renderers.spec.RendererSpec`
(strings are parsed first), whose ``adapter`` is its kind's declaration.
"""
from __future__ import annotations

import builtins
from dataclasses import replace

from .base import Adapter, Capabilities, Renderer, RendererError
from .registry import ADAPTERS
from .spec import RendererSpec

__all__ = ["Renderer", "RendererSpec", "make_renderer", "RendererError", "object_spec", "Adapter", "Capabilities",
           "ADAPTERS"]


def make_renderer(spec: RendererSpec | str) -> Renderer:
    """The adapter for ``spec`` (with its planted gain, if any); a bad spec raises FurnaceError."""
    spec = RendererSpec.parse(spec)
    r = spec.adapter.make(spec)
    if spec.gain != 1.0:
        from .base import Gained
        r = Gained(r, spec.gain)
    return r


def object_spec(obj, *, name: str | None = None, independent_pixels: bool | None = None,
                pixel_filter: str | None = None) -> RendererSpec:
    """A spec naming ``obj`` (an object with ``render(scene, spp, seed)`` or a function of those
    arguments), registered in this process. Its text, ``python:<module>:<qualname>``, names its
    cases and keys their seeds, so the same renderer object gives the same seeds in every run."""
    from ..errors import FurnaceError
    from .callable import register
    fn = getattr(obj, "render", None)
    # (``builtins``: this package's namespace holds its module ``callable``)
    fn = fn if builtins.callable(fn) else obj
    if not builtins.callable(fn):
        raise FurnaceError(f"renderer {obj!r} has no render(scene, spp, seed) method and is not callable")
    owner = obj if fn is obj else type(obj)
    module = getattr(owner, "__module__", None) or "__main__"
    qual = getattr(owner, "__qualname__", None) or type(owner).__name__
    spec = RendererSpec.parse(f"python:{module}:{qual}".replace("<", "").replace(">", ""), display=name,
                              independent_pixels=independent_pixels, pixel_filter=pixel_filter)
    return replace(spec, handle=register(fn, name or spec.text), parallel=False)
