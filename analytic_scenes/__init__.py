"""Analytic scenes: the scene model, the catalogue of closed-form scenes, exporters."""
from .model import *  # noqa: F401,F403
from .model import __all__ as _model_all
from .catalogue import AnalyticScene, CATALOGUE, UnknownSceneError, names
from .catalogue import get as _catalogue_get
from .reference import Reference, pixel_reference
from .stress import member as _stress_member
from . import user
from .user import UserScene, load_scene_file
from .entry import SceneEntry


def get(name: str) -> SceneEntry:
    """A catalogue scene, a member ``stress:FAMILY@VALUE`` of a stress family
    (``analytic_scenes.stress``: generated from the scene model, not listed in the catalogue), or
    a scene the user registered, ``user:NAME`` (``analytic_scenes.user``: no closed form)."""
    if name.startswith("stress:"):
        return _stress_member(name)
    if name.startswith(user.PREFIX):
        return user.get(name)
    return _catalogue_get(name)


__all__ = list(_model_all) + ["AnalyticScene", "CATALOGUE", "UnknownSceneError", "get", "names",
                              "Reference", "pixel_reference", "UserScene", "load_scene_file", "user", "SceneEntry"]
