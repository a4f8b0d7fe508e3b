"""Calibration self-test: p-values uniform under the null, power as advertised."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import checks
from .distributions import ks_test

__all__ = ["Calibration", "calibrate_one_sample", "calibrate_two_sample", "null_generators"]


def null_generators():
    """Named per-sample distributions with mean 1: normal and heavy-tailed lognormal."""
    return {
        "normal": lambda rng, size: rng.normal(1.0, 0.5, size),
        "lognormal": lambda rng, size: rng.lognormal(-0.5, 1.0, size),     # mean exp(0) = 1, skewed
        "exponential": lambda rng, size: rng.exponential(1.0, size),
    }


@dataclass(frozen=True)
class Calibration:
    p_values: np.ndarray
    ks_d: float
    ks_p: float
    rejection_rate: float
    alpha: float


def _batches(gen, rng, B, spp, shape, bias=0.0):
    x = gen(rng, (B, spp) + shape)
    return x.mean(1) * (1.0 + bias)


def calibrate_one_sample(gen: Callable, *, n_sets: int = 400, B: int = 16, spp: int = 32,
                         shape=(4, 4, 3), alpha: float = 0.01, seed: int = 0, bias: float = 0.0) -> Calibration:
    """Runs ``global_mean_test`` on ``n_sets`` synthetic data sets (reference 1)."""
    rng = np.random.default_rng(seed)
    ref = np.ones(shape)
    mask = np.ones(shape[:2], bool)
    ps = np.array([checks.global_mean_test(_batches(gen, rng, B, spp, shape, bias), ref, mask, alpha).p_value
                   for _ in range(n_sets)])
    d, p = ks_test(ps)
    return Calibration(ps, d, p, float(np.mean(ps <= alpha)), alpha)


def calibrate_two_sample(gen: Callable, *, n_sets: int = 400, B: int = 16, spp: int = 32,
                         shape=(4, 4, 3), alpha: float = 0.01, seed: int = 0, bias: float = 0.0) -> Calibration:
    rng = np.random.default_rng(seed)
    mask = np.ones(shape[:2], bool)
    ps = np.array([checks.welch_global(_batches(gen, rng, B, spp, shape, bias),
                                       _batches(gen, rng, B + 4, spp, shape), mask, alpha).p_value
                   for _ in range(n_sets)])
    d, p = ks_test(ps)
    return Calibration(ps, d, p, float(np.mean(ps <= alpha)), alpha)
