"""What :func:`analytic_scenes.get` returns, whatever the scene: one protocol.

A catalogue scene (:class:`~analytic_scenes.catalogue.AnalyticScene`), a member of a stress
family (an ``AnalyticScene`` too) and a scene a user brings
(:class:`~analytic_scenes.user.UserScene`) all answer these, so no caller asks which it has.
"""
from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

from .model import Scene

__all__ = ["SceneEntry"]


@runtime_checkable
class SceneEntry(Protocol):
    name: str
    summary: str
    tags: tuple
    closed_form: bool
    """Whether the entry has a closed form (``reference``); a user scene has none and is judged
    against a second renderer."""
    variances: dict
    """Estimator name -> its per-sample variance in closed form, where theory gives one."""
    truncated: Callable | None
    """(scene, max_depth) -> the closed form of paths of at most max_depth vertices, or None."""

    def scene(self, width: int | None = None, height: int | None = None) -> Scene: ...

    def reference(self, scene: Scene | None = None, measurement: str = "box"): ...

    def variance(self, variant: str, scene: Scene | None = None, measurement: str = "box"): ...
