"""Pixel reconstruction filters, as renderers apply them, for the filtered pixel measurement.

A renderer that splats each sample into the pixels around it with weights
f(x - c) f(y - c') (separable, as Mitsuba 3, pbrt-v4 and Cycles do) and divides by the
summed weights measures, in expectation (to O(1/N)), pixel (i, j) =

    integral of f(x - c_j) f(y - c_i) L(x, y) over the filter's support  /  integral of f f,

with the support cut by the film when samples are drawn on the film only (``film``:
Mitsuba's default ``sample_border = false``) or not (``open``: a renderer that samples
each pixel's own filter footprint, as pbrt-v4 does). Written forms::

    box                      radius 1/2, weight 1 (each sample in its own pixel)
    tent:R                   1 - |x|/R
    gaussian:S[,R]           exp(-x^2 / 2S^2) - exp(-R^2 / 2S^2), R = 4S by default (Mitsuba;
                             pbrt-v4's default is gaussian:0.5,1.5)
    blackman-harris:W        the four-term Blackman-Harris window over a full width W (Cycles: 1.5)
    mitchell:B,C[,R]         Mitchell-Netravali, radius R (default 2); negative lobes
    ... and any of them with @open for an uncut support (default @film).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PixelFilter", "parse_filter", "FilterError", "BOX"]


class FilterError(ValueError):
    pass


KINDS = ("box", "tent", "gaussian", "blackman-harris", "mitchell")


@dataclass(frozen=True)
class PixelFilter:
    kind: str
    params: tuple = ()
    border: str = "film"

    @property
    def radius(self) -> float:
        """Half-width of the support in pixels."""
        if self.kind == "box":
            return 0.5
        if self.kind == "tent":
            return self.params[0]
        if self.kind == "gaussian":
            return self.params[1]
        if self.kind == "blackman-harris":
            return self.params[0] / 2.0
        return self.params[2]                     # mitchell

    @property
    def text(self) -> str:
        args = ",".join(f"{p:g}" for p in self.params)
        return self.kind + (f":{args}" if args else "") + ("@open" if self.border == "open" else "")

    @property
    def wider_than_a_pixel(self) -> bool:
        """Whether a sample reaches more than its own pixel (then pixels are correlated)."""
        return self.kind != "box"

    def weight(self, x) -> np.ndarray:
        """The 1D weight at offsets ``x`` (pixels) from the pixel centre; 0 outside the support."""
        x = np.abs(np.asarray(x, float))
        r = self.radius
        inside = x <= r if self.kind != "box" else x < r
        if self.kind == "box":
            w = np.ones_like(x)
        elif self.kind == "tent":
            w = 1.0 - x / r
        elif self.kind == "gaussian":
            s = self.params[0]
            w = np.maximum(0.0, np.exp(-x * x / (2 * s * s)) - math.exp(-r * r / (2 * s * s)))
        elif self.kind == "blackman-harris":
            t = 2.0 * math.pi * (x / self.params[0] + 0.5)
            w = 0.35875 - 0.48829 * np.cos(t) + 0.14128 * np.cos(2 * t) - 0.01168 * np.cos(3 * t)
        else:
            b, c = self.params[0], self.params[1]
            y = 2.0 * x / r
            w = np.where(y < 1.0,
                         ((12 - 9 * b - 6 * c) * y ** 3 + (-18 + 12 * b + 6 * c) * y ** 2 + (6 - 2 * b)) / 6.0,
                         ((-b - 6 * c) * y ** 3 + (6 * b + 30 * c) * y ** 2 + (-12 * b - 48 * c) * y
                          + (8 * b + 24 * c)) / 6.0)
        return np.where(inside, w, 0.0)


BOX = PixelFilter("box")


def parse_filter(text) -> PixelFilter:
    """A written filter (see the module); a malformed one raises FilterError naming the problem."""
    if isinstance(text, PixelFilter):
        return text
    if not isinstance(text, str) or not text.strip():
        raise FilterError(f"pixel filter must be a name such as box or gaussian:0.5, got {text!r}")
    body, _, border = text.strip().partition("@")
    border = border or "film"
    if border not in ("film", "open"):
        raise FilterError(f"pixel filter {text!r}: the support is cut by the film (@film) or not (@open), "
                          f"not @{border}")
    kind, _, args = body.partition(":")
    if kind not in KINDS:
        raise FilterError(f"unknown pixel filter {kind!r} in {text!r}; use one of {', '.join(KINDS)}")
    try:
        vals = tuple(float(a) for a in args.split(",")) if args else ()
    except ValueError:
        raise FilterError(f"pixel filter {text!r}: parameters must be numbers separated by commas") from None
    if any(not math.isfinite(v) for v in vals):
        raise FilterError(f"pixel filter {text!r}: parameters must be finite")
    need = {"box": (0, 0), "tent": (1, 1), "gaussian": (1, 2), "blackman-harris": (1, 1), "mitchell": (2, 3)}[kind]
    if not need[0] <= len(vals) <= need[1]:
        form = {"box": "box", "tent": "tent:RADIUS", "gaussian": "gaussian:STDDEV[,RADIUS]",
                "blackman-harris": "blackman-harris:WIDTH", "mitchell": "mitchell:B,C[,RADIUS]"}[kind]
        raise FilterError(f"pixel filter {text!r}: write it as {form}")
    if kind == "gaussian" and len(vals) == 1:
        vals = (vals[0], 4.0 * vals[0])
    if kind == "mitchell" and len(vals) == 2:
        vals = vals + (2.0,)
    positive = vals if kind != "mitchell" else vals[2:]
    if any(v <= 0 for v in positive):
        raise FilterError(f"pixel filter {text!r}: widths, radii and deviations must be > 0")
    f = PixelFilter(kind, vals, border)
    if f.radius > 16:
        raise FilterError(f"pixel filter {text!r}: a radius of {f.radius:g} pixels is beyond what furnace integrates "
                          "(16)")
    return f
