"""Any Python function ``render(scene, spp, seed)`` returning an (H, W, 3)
array or a :class:`~harness.batch.Batch`, named by a ``python:module:function``
spec or handed over as an object (the API): an object with a ``render``
method, or a plain function, is kept in this process's registry and named by
a spec with its ``handle``.

``ADAPTER`` declares what such a renderer is to furnace: images (or the Batch it returns; the
plan reads images only), pixels independent only if declared, batches in parallel processes
(one after another for an object handed to the API: it lives in this process), reproducibility
probed, any pixel filter (declared), and the diagnose axes its keyword arguments take
(:data:`VARIATION_FIELDS`)."""
from __future__ import annotations

import importlib
import itertools
import time

from ..batch import Batch
from ..errors import FurnaceError
from .base import Adapter, Capabilities, RendererError, batch_from_image, vary_by_fields

__all__ = ["CallableRenderer", "ADAPTER", "import_callable", "register", "registered"]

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
        except SystemExit as e:  # a renderer that calls sys.exit ends its render, not furnace
            raise RendererError(f"{self.name} called sys.exit({e.code!r})") from None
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
    except SystemExit as e:
        raise FurnaceError(f"importing {mod!r} for {spec!r} called sys.exit({e.code!r})") from None
    except Exception as e:  # ImportError, a SyntaxError in it, anything its import raises, a relative name
        raise FurnaceError(f"cannot import {mod!r} for {spec!r}: {type(e).__name__}: {e}") from None
    f = getattr(m, fn, None)
    if f is None:
        raise FurnaceError(f"module {mod!r} has no attribute {fn!r}")
    return CallableRenderer(f, name=spec)


def register(fn, name: str) -> int:
    """Keep a renderer function in this process's registry; its handle."""
    handle = next(_HANDLES)
    _OBJECTS[handle] = CallableRenderer(fn, name=name)
    return handle


def registered(spec) -> CallableRenderer:
    try:
        return _OBJECTS[spec.handle]
    except KeyError:
        raise FurnaceError(f"renderer {spec.text!r} was handed to another process's API call; "
                           "name it as python:module:function to render it here") from None


class CallableAdapter(Adapter):
    kind = "python"
    title = "the function"
    written = "python:<module>:<function>"
    usage = "python:"
    capabilities = Capabilities(moments=False, audit=False, independent_pixels=None, parallel=True,
                                reproducible="probed", pixel_filters="any", cost="measured", variation=True)

    def check_name(self, name: str, text: str) -> None:
        import re
        mod, _, fn = name.rpartition(":")
        dotted = r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*"
        if not mod or not fn or not re.fullmatch(dotted, mod) or not re.fullmatch(dotted, fn):
            raise FurnaceError(f"python renderer spec must be python:<module>:<function> (dotted names), got {text!r}")

    def display(self, spec) -> str:
        return f"python:{spec.name.rpartition(':')[2]}"

    def make(self, spec):
        r = registered(spec) if spec.handle else import_callable(spec)
        if spec.variation:
            r = r.varied({k: typed_variation(v) for k, v in spec.variation})
        return r

    def vary(self, axis: str, spec, ctx):
        return vary_by_fields(axis, spec, ctx, self.make(spec).accepts)


def typed_variation(v: str):
    """A variation's value as a function receives it: max_depth an int, the others strings."""
    try:
        return int(v)
    except ValueError:
        return v


ADAPTER = CallableAdapter()
