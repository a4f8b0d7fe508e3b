"""Renderer adapters behind one protocol: ``render(scene, spp, seed) -> Batch``.

Each adapter is built from a parsed :class:`~harness.spec.RendererSpec`
(strings are parsed first): ``reference`` (our NumPy tracer), ``mitsuba``,
``cmd`` (an external command writing an EXR), ``python`` (a callable).
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

from ..batch import Batch
from ..errors import FurnaceError
from ..spec import RendererSpec

__all__ = ["Renderer", "make_renderer", "RendererError"]


class RendererError(FurnaceError):
    """A renderer failed (crashed, hung, wrote a bad image); one-line message."""

    def __init__(self, message: str):
        super().__init__(message, code=1)


@runtime_checkable
class Renderer(Protocol):
    name: str

    def render(self, scene, spp: int, seed: int) -> Batch: ...


def make_renderer(spec: RendererSpec | str) -> Renderer:
    """The adapter for ``spec``; a bad spec raises FurnaceError (one line)."""
    spec = RendererSpec.parse(spec)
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
    from .callable import import_callable
    return import_callable(spec)
