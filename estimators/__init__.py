"""The NumPy reference path tracer."""
from .config import ConfigError, EstimatorConfig
from .variants import VARIANTS, UnknownVariantError, applicable, get_variant, variant_names

__all__ = ["ConfigError", "EstimatorConfig", "VARIANTS", "UnknownVariantError", "applicable",
           "get_variant", "variant_names", "ReferenceRenderer"]


def __getattr__(name):
    if name == "ReferenceRenderer":
        from .renderer import ReferenceRenderer
        return ReferenceRenderer
    raise AttributeError(name)
