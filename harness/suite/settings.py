"""``Settings``: what a run is. The run's input, and the key under which the
run store finds it again for ``--resume``. Options that do not change a
result (workers, progress, where reports go) are not settings."""
from __future__ import annotations

import math
from dataclasses import dataclass

import analytic_scenes as A

from ..errors import FurnaceError
from ..renderers.spec import RendererSpec

__all__ = ["Settings", "PROFILE_NAMES", "AGAINST"]

PROFILE_NAMES = ("quick", "full", "stress")
AGAINST = ("closed-form", "reference", "mitsuba")
"""What a renderer is judged against: the closed forms, or (two-sample tests, added to the closed
forms where a scene has them) our tracer's mis-power or Mitsuba's path tracer."""


@dataclass(frozen=True)
class Settings:
    """command
        'suite' (the reference tracer's own suite, or one renderer's unbiasedness checks) or
        'validate' (another renderer through the checks).
    renderer
        the renderer under test; None: the reference tracer's suite of estimators.
    scenes, estimators
        catalogue scenes (None: all) and reference variants (None: the profile's plan).
    against
        'closed-form', or 'reference' / 'mitsuba' to add two-sample tests against our tracer or
        Mitsuba's ``path`` (a user scene, which has no closed form, is judged by these alone; with
        'closed-form' it is compared with our tracer).
    alpha, target_bias, tolerance, profile, seed
        family-wise false-positive rate; relative bias each verdict plans to detect with 99%
        power; practical tolerance of the bias tests; sample-size profile; run seed.
    consistent
        the renderer's estimator is declared consistent rather than unbiased (``--consistent``;
        an adapter may declare it too): its cases run the consistency check (a ladder of N)
        instead of the tests of one N, which its expected bias at every finite N would fail.
    """

    command: str = "suite"
    renderer: RendererSpec | None = None
    scenes: tuple | None = None
    estimators: tuple | None = None
    against: str = "closed-form"
    alpha: float = 0.01
    target_bias: float = 0.01
    tolerance: float = 0.0
    profile: str = "quick"
    seed: int = 0
    consistent: bool = False

    def __post_init__(self):
        if self.command not in ("suite", "validate", "stress", "diagnose"):
            raise FurnaceError(f"Settings.command must be suite, validate, stress or diagnose, got {self.command!r}")
        if self.renderer is not None and not isinstance(self.renderer, RendererSpec):
            object.__setattr__(self, "renderer", RendererSpec.parse(self.renderer))
        for name in ("scenes", "estimators"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, tuple(v))
        if not (isinstance(self.alpha, (int, float)) and 0 < self.alpha <= 0.5):
            raise FurnaceError(f"alpha must be in (0, 0.5], got {self.alpha!r}")
        if not (isinstance(self.target_bias, (int, float)) and math.isfinite(self.target_bias) and self.target_bias > 0):
            raise FurnaceError(f"target bias must be a number > 0, got {self.target_bias!r}")
        if not (isinstance(self.tolerance, (int, float)) and math.isfinite(self.tolerance) and self.tolerance >= 0):
            raise FurnaceError(f"tolerance must be a number >= 0, got {self.tolerance!r}")
        if self.profile not in PROFILE_NAMES:
            raise FurnaceError(f"profile must be one of {', '.join(PROFILE_NAMES)}, got {self.profile!r}")
        if self.against not in AGAINST:
            raise FurnaceError(f"against must be one of {', '.join(AGAINST)}, got {self.against!r}")
        if not isinstance(self.consistent, bool):
            raise FurnaceError(f"consistent must be True or False, got {self.consistent!r}")
        if self.consistent and self.renderer is None:
            raise FurnaceError("--consistent declares the renderer under test consistent: give --renderer")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise FurnaceError(f"seed must be an integer >= 0, got {self.seed!r}")

    def _user_scene_digests(self) -> dict:
        """A user scene's content is part of the run's identity (absent when there is none, so
        that the keys of earlier runs stay as they were)."""
        users = [s for s in self.scenes or () if s.startswith(A.user.PREFIX)]
        return {"user_scenes": {s: A.get(s).digest for s in users}} if users else {}

    def key(self) -> dict:
        """The run's identity in the store (JSON): everything that changes a result."""
        r = self.renderer
        return {"command": self.command,
                # (not the cmd: time limit: a run may be resumed with a longer one)
                "renderer": None if r is None else {"text": r.text, "scene_format": r.scene_format,
                                                    "independent_pixels": r.independent_pixels, "gain": r.gain,
                                                    **({"pixel_filter": r.pixel_filter}
                                                       if r.pixel_filter != "box" else {})},
                "scenes": list(self.scenes) if self.scenes else None,
                **self._user_scene_digests(),
                "estimators": list(self.estimators) if self.estimators else None,
                "against": self.against, "alpha": self.alpha, "target_bias": self.target_bias,
                "tolerance": self.tolerance, "profile": self.profile, "seed": self.seed,
                # (absent when not declared, so that the keys of earlier runs stay as they were)
                **({"consistent": True} if self.consistent else {})}
