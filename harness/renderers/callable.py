"""Any Python function ``render(scene, spp, seed)`` returning an (H, W, 3)
array or a :class:`~harness.batch.Batch`, named by a ``python:module:function``
spec or handed over as an object (the API): an object with a ``render``
method, or a plain function, is kept in this process's registry and named by
a spec with its ``handle``."""
from __future__ import annotations

import importlib
import itertools
import time
from dataclasses import replace

from ..batch import Batch
from ..errors import FurnaceError
from ..spec import RendererSpec
from .base import RendererError, batch_from_image

_OBJECTS: dict = {}
_HANDLES = itertools.count(1)


class CallableRenderer:
    def __init__(self, fn, name: str | None = None, variation: dict | None = None):
        if not callable(fn):
            raise FurnaceError(f"renderer {fn!r} is not callable")
        self.fn = fn
        self.name = name or f"python:{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', fn)}"
        self.variation = dict(variation or {})

    def accepts(self, field: str) -> bool:
        """Whether the function takes a diagnosis field as a keyword (or **kwargs)."""
        import inspect
        try:
            ps = inspect.signature(self.fn).parameters.values()
        except (TypeError, ValueError):
            return False
        return any(p.name == field and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) or p.kind == p.VAR_KEYWORD
                   for p in ps)

    def varied(self, variation: dict) -> "CallableRenderer":
        return CallableRenderer(self.fn, self.name, variation)

    def render(self, scene, spp: int, seed: int) -> Batch:
        t0 = time.perf_counter()
        try:
            out = self.fn(scene, spp, seed, **self.variation)
        except Exception as e:  # a user's renderer crashing is a finding, not our traceback
            raise RendererError(f"{self.name} raised {type(e).__name__}: {e}") from None
        dt = time.perf_counter() - t0
        if isinstance(out, Batch):
            return out
        return batch_from_image(out, scene, spp, seed, dt, self.name)


def import_callable(spec):
    """The callable named by a ``python:<module>:<function>`` spec."""
    mod, _, fn = spec.name.rpartition(":")
    spec = spec.text
    try:
        m = importlib.import_module(mod)
    except ImportError as e:
        raise FurnaceError(f"cannot import {mod!r} for {spec!r}: {e}") from None
    f = getattr(m, fn, None)
    if f is None:
        raise FurnaceError(f"module {mod!r} has no attribute {fn!r}")
    return CallableRenderer(f, name=spec)


def object_spec(obj, *, name: str | None = None, independent_pixels: bool | None = None,
                pixel_filter: str | None = None) -> RendererSpec:
    """A spec naming ``obj`` (an object with ``render(scene, spp, seed)`` or a function of those
    arguments), registered in this process. Its text, ``python:<module>:<qualname>``, names its
    cases and keys their seeds, so the same renderer object gives the same seeds in every run."""
    fn = getattr(obj, "render", None)
    fn = fn if callable(fn) else obj
    if not callable(fn):
        raise FurnaceError(f"renderer {obj!r} has no render(scene, spp, seed) method and is not callable")
    owner = obj if fn is obj else type(obj)
    module = getattr(owner, "__module__", None) or "__main__"
    qual = getattr(owner, "__qualname__", None) or type(owner).__name__
    handle = next(_HANDLES)
    spec = RendererSpec.parse(f"python:{module}:{qual}".replace("<", "").replace(">", ""), display=name,
                              independent_pixels=independent_pixels, pixel_filter=pixel_filter)
    _OBJECTS[handle] = CallableRenderer(fn, name=name or spec.text)
    return replace(spec, handle=handle, parallel=False)


def registered(spec: RendererSpec) -> CallableRenderer:
    try:
        return _OBJECTS[spec.handle]
    except KeyError:
        raise FurnaceError(f"renderer {spec.text!r} was handed to another process's API call; "
                           "name it as python:module:function to render it here") from None
