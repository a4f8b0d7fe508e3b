"""The struct-of-arrays kernel for diffuse scenes lit by area lights.

Split at its seams: :mod:`.sampling` (random numbers, direction and sphere
sampling), :mod:`.geometry` (shapes, hits, normals, shadow rays),
:mod:`.lights` (light geometry, light sampling, the pdf of a BSDF hit) and
:mod:`.kernel` (the pool of paths and the bounce: emission, next-event
estimation, direction sampling, Russian roulette). :mod:`.rows` holds the row
arithmetic they share.
"""
from .kernel import FastTracer, ineligible

__all__ = ["FastTracer", "ineligible"]
