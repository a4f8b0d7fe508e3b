"""What every adapter shares: the protocol, the error a failing renderer raises, and the
check of an image a renderer returns."""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ..batch import Batch
from ..errors import FurnaceError

__all__ = ["Renderer", "RendererError", "batch_from_image", "Gained"]


class RendererError(FurnaceError):
    """A renderer failed (crashed, hung, wrote a bad image); one-line message."""

    def __init__(self, message: str):
        super().__init__(message, code=1)


@runtime_checkable
class Renderer(Protocol):
    name: str

    def render(self, scene, spp: int, seed: int) -> Batch: ...


def batch_from_image(img, scene, spp, seed, seconds, name) -> Batch:
    """Validate a renderer's image: shape (H, W, 3) of the scene's camera; NaN/Inf counted."""
    cam = scene.camera
    try:
        arr = np.asarray(img, dtype=np.float64)
    except (TypeError, ValueError):
        raise RendererError(f"{name} returned {type(img).__name__}, not an image array") from None
    if arr.ndim == 3 and arr.shape[2] == 4:
        arr = arr[..., :3]
    if arr.shape != (cam.height, cam.width, 3):
        raise RendererError(f"{name} returned an image of shape {arr.shape}; expected ({cam.height}, {cam.width}, 3)")
    bad = ~np.isfinite(arr)
    nonfinite = int(np.any(bad, axis=2).sum())
    return Batch(mean=arr, spp=spp, seed=seed, seconds=seconds, nonfinite=nonfinite,
                 meta={"renderer": name, "nonfinite_pixels": nonfinite})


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
