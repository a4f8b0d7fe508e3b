"""The NumPy reference tracer: estimators, their configuration, and per-pixel sums.

It ends at raw sums (:func:`estimators.render.render_sums`); the adapter that
turns them into a harness ``Batch`` is ``harness.renderers.reference``.
"""
from .config import ConfigError, EstimatorConfig
from .variants import VARIANTS, UnknownVariantError, applicable, get_variant, variant_names

__all__ = ["ConfigError", "EstimatorConfig", "VARIANTS", "UnknownVariantError", "applicable",
           "get_variant", "variant_names"]
