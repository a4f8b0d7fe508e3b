"""Correct renderers whose batch means are heavy-tailed, for calibrating the verdicts
(``python:benchmarks.heavy_tails:FUNCTION`` with the repository root on the path).

* ``random_factor``: the whole image carries one random factor per render, lognormal with
  mean 1 (sigma 0.3), as a Metropolis renderer that estimates its normalisation per render;
* ``few_light_paths``: the image is our tracer's times a factor shared by every pixel from
  a handful of random "light paths" per render (the mean of 4 exponential variables):
  errors correlated across the whole image, skewed batch means.
Both are unbiased: E[factor] = 1 exactly.
"""
import numpy as np

from harness.renderers.reference import ReferenceRenderer

_R = ReferenceRenderer("mis-power")


def random_factor(scene, spp, seed):
    rng = np.random.default_rng([seed, 7])
    s = 0.3
    return _R.render(scene, spp, seed).mean * rng.lognormal(-s * s / 2, s)


def few_light_paths(scene, spp, seed):
    rng = np.random.default_rng([seed, 11])
    return _R.render(scene, spp, seed).mean * rng.exponential(1.0, 4).mean()
