"""Scenes a user brings: a :class:`~analytic_scenes.model.Scene` object (the API) or a
scene file (``furnace validate --scene-file``, the JSON of ``furnace export``).

They have no closed form, so nothing is judged against one: the harness compares the
renderer under test with a second renderer on them (the two-sample test). A user
scene is registered in this process under ``user:<name>`` so that
:func:`analytic_scenes.get` finds it like a catalogue entry; its ``digest`` (of the
scene's JSON) is part of a run's identity, so an edited file is never resumed from
batches of the old one.
"""
from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path

from .catalogue import UnknownSceneError
from .model import Scene, SceneError

__all__ = ["UserScene", "register", "get", "load_scene_file", "names", "PREFIX"]

PREFIX = "user:"
_REG: dict = {}


@dataclass(frozen=True)
class UserScene:
    """A scene without a closed form: ``closed_form`` is False, and it has no theory variances
    and no truncated form. ``scene(size, size)`` keeps the camera's aspect: ``size`` is its width."""
    name: str
    summary: str
    base: Scene
    digest: str
    source: str = ""
    variances: dict = field(default_factory=dict)
    truncated: None = None
    tags: tuple = ("user",)
    closed_form = False

    def scene(self, width: int | None = None, height: int | None = None) -> Scene:
        if width is None:
            return self.base
        cam = self.base.camera
        h = max(1, round(width * cam.height / cam.width)) if height == width else (height or width)
        return self.base.with_resolution(width, h)

    def reference(self, *a, **k):
        raise SceneError(f"{self.name} has no closed form: it is judged against a second renderer")

    def variance(self, *a, **k):
        return None


def _lit(scene: Scene) -> bool:
    """Whether anything in the scene emits: its answer is zero everywhere otherwise."""
    env = scene.environment is not None and max(scene.environment.radiance) > 0
    return env or any(o.emitter is not None and max(o.emitter.radiance) > 0 for o in scene.objects) \
        or any(max(p.intensity) > 0 for p in scene.point_lights)


def _digest(scene: Scene) -> str:
    from .export import to_json
    return hashlib.sha1(to_json(scene, indent=None).encode()).hexdigest()[:12]


def register(scene: Scene, name: str | None = None, source: str = "") -> str:
    """Registers ``scene`` and returns its name, ``user:<name>`` (default: ``user:scene-<digest>``).
    The same name for another scene is refused (SceneError)."""
    if not isinstance(scene, Scene):
        raise SceneError(f"a user scene must be a Scene, got {type(scene).__name__}")
    if not _lit(scene):
        raise SceneError("the scene has no light (no emitter, environment or point light with radiance > 0): its "
                         "answer is zero everywhere, so no renderer can be verified on it")
    d = _digest(scene)
    label = name or f"scene-{d}"
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._@+-]*", label):
        raise SceneError(f"scene name {label!r}: use letters, digits and . _ @ + - (no spaces)")
    full = PREFIX + label.removeprefix(PREFIX)
    old = _REG.get(full)
    if old is not None and old.digest != d:
        raise SceneError(f"scene name {full!r} is already taken by another scene")
    _REG[full] = UserScene(full, f"user scene{(' from ' + source) if source else ''}", scene, d, source)
    return full


def load_scene_file(path) -> str:
    """Reads a furnace scene JSON file (``furnace export --format json``) and registers it under
    its file name's stem; a malformed file raises SceneError naming the file and the field."""
    from .export import from_json
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as e:
        raise SceneError(f"cannot read scene file {path}: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise SceneError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start}): a scene file is JSON") from None
    try:
        scene = from_json(text)
    except SceneError as e:
        raise SceneError(f"{path}: {e}") from None
    stem = re.sub(r"[^A-Za-z0-9._@+-]", "-", p.stem) or "scene"
    return register(scene, stem, str(p))


def get(name: str) -> UserScene:
    try:
        return _REG[name]
    except KeyError:
        raise UnknownSceneError(f"unknown user scene {name!r} (register it with a Scene object or --scene-file)") \
            from None


def names() -> list:
    return list(_REG)
