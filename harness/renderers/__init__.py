"""Renderer adapters behind one protocol: ``render(scene, spp, seed) -> Batch``.

Each adapter is built from a parsed :class:`~harness.spec.RendererSpec`
(strings are parsed first): ``reference`` (our NumPy tracer), ``mitsuba``,
``cmd`` (an external command writing an EXR), ``python`` (a callable).
"""
from __future__ import annotations

from ..spec import RendererSpec
from .base import Renderer, RendererError

__all__ = ["Renderer", "make_renderer", "RendererError"]


def make_renderer(spec: RendererSpec | str) -> Renderer:
    """The adapter for ``spec`` (with its planted gain, if any); a bad spec raises FurnaceError."""
    spec = RendererSpec.parse(spec)
    r = _adapter(spec)
    if spec.gain != 1.0:
        from .base import Gained
        r = Gained(r, spec.gain)
    return r


def _adapter(spec: RendererSpec) -> Renderer:
    if spec.kind == "reference":
        from .reference import ReferenceRenderer
        r = ReferenceRenderer(spec.config())
        r.name = spec.text
        return r
    if spec.kind == "mitsuba":
        from .mitsuba import MitsubaRenderer
        return MitsubaRenderer.from_spec(spec)
    if spec.kind == "cmd":
        from .command import CommandRenderer
        return CommandRenderer(spec)
    if spec.kind == "cycles":
        from .cycles import CyclesRenderer
        return CyclesRenderer(spec)
    from .callable import import_callable, registered
    r = registered(spec) if spec.handle else import_callable(spec)
    if spec.variation:
        r = r.varied({k: typed_variation(v) for k, v in spec.variation})
    return r


def typed_variation(v: str):
    """A variation's value as a function receives it: max_depth an int, the others strings."""
    try:
        return int(v)
    except ValueError:
        return v
