"""Any Python function ``render(scene, spp, seed)`` returning an (H, W, 3)
array or a :class:`~harness.batch.Batch`."""
from __future__ import annotations

import importlib
import time


from ..batch import Batch
from ..errors import FurnaceError
from .base import RendererError, batch_from_image


class CallableRenderer:
    def __init__(self, fn, name: str | None = None):
        if not callable(fn):
            raise FurnaceError(f"renderer {fn!r} is not callable")
        self.fn = fn
        self.name = name or f"python:{getattr(fn, '__module__', '?')}:{getattr(fn, '__qualname__', fn)}"

    def render(self, scene, spp: int, seed: int) -> Batch:
        t0 = time.perf_counter()
        try:
            out = self.fn(scene, spp, seed)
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
