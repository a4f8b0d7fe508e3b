"""Streaming per-pixel mean and M2 (Welford / Chan et al. merge), float64."""
from __future__ import annotations

import numpy as np

__all__ = ["Welford"]


class Welford:
    """Running mean and sum of squared deviations per element.

    ``add(x)`` takes one observation per element (an array of the accumulator's
    shape); ``merge`` combines two accumulators exactly (Chan, Golub & LeVeque
    1979). Constant input keeps M2 exactly zero: each deviation is x - mean = 0.
    """

    def __init__(self, shape=()):
        self.n = 0
        self.mean = np.zeros(shape)
        self.m2 = np.zeros(shape)

    def add(self, x):
        x = np.asarray(x, dtype=np.float64)
        if x.shape != self.mean.shape:
            raise ValueError(f"Welford.add: shape {x.shape} differs from {self.mean.shape}")
        self.n += 1
        delta = x - self.mean
        self.mean = self.mean + delta / self.n
        self.m2 = self.m2 + delta * (x - self.mean)
        return self

    def merge(self, other: "Welford") -> "Welford":
        if other.mean.shape != self.mean.shape:
            raise ValueError("Welford.merge: shapes differ")
        out = Welford(self.mean.shape)
        n = self.n + other.n
        if n == 0:
            return out
        delta = other.mean - self.mean
        out.n = n
        out.mean = self.mean + delta * (other.n / n)
        out.m2 = self.m2 + other.m2 + delta * delta * (self.n * other.n / n)
        return out

    @property
    def variance(self):
        """Unbiased sample variance (n - 1 denominator); NaN for n < 2."""
        if self.n < 2:
            return np.full(self.mean.shape, np.nan)
        return self.m2 / (self.n - 1)
