"""Analytic scenes: the scene model, the catalogue of closed-form scenes, exporters."""
from .model import *  # noqa: F401,F403
from .model import __all__ as _model_all
from .catalogue import AnalyticScene, CATALOGUE, UnknownSceneError, get, names
from .reference import Reference, pixel_reference

__all__ = list(_model_all) + ["AnalyticScene", "CATALOGUE", "UnknownSceneError", "get", "names",
                              "Reference", "pixel_reference"]
