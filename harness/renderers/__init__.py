"""Renderer adapters behind one protocol: ``render(scene, spp, seed) -> Batch``.

Specs (strings, so they cross process boundaries and live in run records):

``reference:<variant>[?key=value&...]``  the NumPy reference tracer
``mitsuba[:<integrator>][?variant=...&max_depth=...]``  Mitsuba 3
``cmd:<template>``  an external command writing an EXR
``python:<module>:<function>``  a Python callable
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable
from urllib.parse import parse_qsl

from ..batch import Batch
from ..errors import FurnaceError

__all__ = ["Renderer", "parse_spec", "make_renderer", "RendererError"]


class RendererError(FurnaceError):
    """A renderer failed (crashed, hung, wrote a bad image); one-line message."""

    def __init__(self, message: str):
        super().__init__(message, code=1)


@runtime_checkable
class Renderer(Protocol):
    name: str

    def render(self, scene, spp: int, seed: int) -> Batch: ...


def parse_spec(spec: str) -> tuple[str, str, dict]:
    """'kind:body?k=v' -> (kind, body, options)."""
    if not isinstance(spec, str) or not spec:
        raise FurnaceError(f"renderer spec must be a non-empty string, got {spec!r}")
    if spec.startswith("cmd:"):
        return "cmd", spec[4:], {}
    head, _, query = spec.partition("?")
    kind, _, body = head.partition(":")
    try:
        opts = dict(parse_qsl(query, strict_parsing=True)) if query else {}
    except ValueError:
        raise FurnaceError(f"renderer options {query!r} are not key=value pairs joined by '&'") from None
    return kind, body, opts


def _typed(v: str):
    for conv in (int, float):
        try:
            return conv(v)
        except ValueError:
            pass
    return {"true": True, "false": False, "none": None}.get(v.lower(), v)


def make_renderer(spec: str, **kw) -> Renderer:
    kind, body, opts = parse_spec(spec)
    if kind == "reference":
        from estimators import UnknownVariantError, ConfigError
        from .reference import ReferenceRenderer
        try:
            r = ReferenceRenderer(body or "mis-power", **{k: _typed(v) for k, v in opts.items()})
        except (UnknownVariantError, ConfigError) as e:
            raise FurnaceError(str(e)) from None
        except TypeError as e:
            raise FurnaceError(f"bad reference renderer option in {spec!r}: {e}") from None
        r.name = spec
        return r
    if kind == "mitsuba":
        from .mitsuba import MitsubaRenderer
        return MitsubaRenderer.from_spec(body, opts, spec=spec)
    if kind == "cmd":
        from .command import CommandRenderer
        return CommandRenderer(body, spec=spec, **kw)
    if kind == "python":
        from .callable import import_callable
        return import_callable(body, spec=spec)
    raise FurnaceError(f"unknown renderer kind {kind!r} in {spec!r}; use reference:, mitsuba, cmd: or python:")
