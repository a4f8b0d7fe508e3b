"""Named estimator variants: the estimators of the path-tracing lecture.

Every name maps to an :class:`EstimatorConfig`. Base names use Russian
roulette with Mitsuba's throughput rule from vertex 5 (unbiased, unbounded
depth); ``-nrr`` turns RR off and truncates at 1000 vertices; ``-rr-albedo``
and ``-rr-weight`` apply the lecture's two survival rules at every vertex.
Light-selection suffixes pick one light uniformly or by power, or send one
shadow ray to every light; ``-solid-angle`` samples sphere lights by cone.
"""
from __future__ import annotations

import difflib
from typing import NamedTuple

from .config import EstimatorConfig

__all__ = ["BROKEN", "Fault", "VARIANTS", "get_variant", "variant_names", "UnknownVariantError", "applicable", "describe"]


class UnknownVariantError(KeyError):
    def __str__(self):
        return self.args[0]


_BASE = {
    "uniform": (EstimatorConfig(direction="uniform", emission="implicit"),
                "uniform hemisphere sampling, emission only where rays hit lights"),
    "brdf": (EstimatorConfig(direction="brdf", emission="implicit"),
             "BRDF importance sampling, emission only where rays hit lights"),
    "light": (EstimatorConfig(direction="brdf", emission="explicit"),
              "explicit light sampling (shadow rays), BRDF sampling to continue"),
    "mis-balance": (EstimatorConfig(emission="mis", heuristic="balance"),
                    "light + BRDF sampling combined by MIS, balance heuristic"),
    "mis-power": (EstimatorConfig(emission="mis", heuristic="power"),
                  "light + BRDF sampling combined by MIS, power heuristic"),
}

VARIANTS: dict[str, tuple[EstimatorConfig, str]] = {}
for _name, (_cfg, _doc) in _BASE.items():
    VARIANTS[_name] = (_cfg, _doc)
    VARIANTS[f"{_name}-nrr"] = (_cfg.replace(rr="none", max_depth=1000), f"{_doc}; no RR, max depth 1000")
    VARIANTS[f"{_name}-rr-albedo"] = (_cfg.replace(rr="albedo", rr_depth=1),
                                      f"{_doc}; RR with q = albedo at every vertex")
    VARIANTS[f"{_name}-rr-weight"] = (_cfg.replace(rr="weight", rr_depth=1),
                                      f"{_doc}; RR with q = sample weight fr cos/p at every vertex")
    if _cfg.uses_light_sampling:
        for _pick, _pdoc in (("uniform", "one light picked uniformly"),
                             ("power", "one light picked in proportion to power"),
                             ("all", "one shadow ray to every light")):
            _suffix = "all-lights" if _pick == "all" else f"{_pick}-pick"
            VARIANTS[f"{_name}-{_suffix}"] = (_cfg.replace(light_pick=_pick), f"{_doc}; {_pdoc}")
        VARIANTS[f"{_name}-solid-angle"] = (_cfg.replace(sphere_sampling="solid_angle"),
                                            f"{_doc}; sphere lights sampled by solid angle")
    if _name.startswith("mis"):
        VARIANTS[f"{_name}-no-rr-in-mis"] = (_cfg.replace(rr="weight", rr_depth=1, mis_rr=False),
                                             f"{_doc}; RR q = sample weight, q left out of the MIS weights")


# Deliberately wrong estimators, to show that the checks catch them. Not
# listed by ``furnace estimators``; reachable as ``broken:<fault>``.
from .config import FAULTS  # noqa: E402


class Fault(NamedTuple):
    """A wrong estimator: its config, what is wrong, and the catalogue scenes on which
    the error shows as a bias (the first that a kernel can render is the one to test)."""

    config: EstimatorConfig
    description: str
    targets: tuple


def _fault(base: str, fault: str, *targets: str) -> Fault:
    return Fault(VARIANTS[base][0].replace(fault=fault), FAULTS[fault], targets)


BROKEN: dict[str, Fault] = {
    "no-rr-division": _fault("brdf-rr-albedo", "no-rr-division", "open-furnace-diffuse", "closed-furnace-0.5"),
    "no-cos": _fault("uniform", "no-cos", "open-furnace-diffuse", "sphere-light-plane"),
    "light-pdf-x2": _fault("light", "light-pdf-x2", "disk-light-plane"),
    "mis-ignores-pick": _fault("mis-balance", "mis-ignores-pick", "rect-lights-plane"),
    "cosine-as-uniform": _fault("brdf", "cosine-as-uniform", "open-furnace-diffuse", "closed-furnace-0.5"),
    "no-env-weight": _fault("mis-balance", "no-env-weight", "open-furnace-diffuse"),
}


def variant_names() -> list[str]:
    return list(VARIANTS)


def get_variant(name: str) -> EstimatorConfig:
    if name.startswith("broken:") and name[7:] in BROKEN:
        return BROKEN[name[7:]].config
    try:
        return VARIANTS[name][0]
    except KeyError:
        close = difflib.get_close_matches(name, variant_names(), n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(close)}?" if close else "; run 'furnace estimators' for the list"
        raise UnknownVariantError(f"unknown estimator {name!r}{hint}") from None


def describe(name: str) -> str:
    if name.startswith("broken:"):
        return BROKEN[name[7:]].description
    return VARIANTS[name][1]


def applicable(scene, config: EstimatorConfig) -> tuple[bool, str]:
    """Whether an estimator can reach all the light of a scene, with the reason
    if not. (Truncation without RR is a bias the suite checks against the
    truncated closed form where the catalogue knows it.)"""
    if scene.point_lights and not config.uses_light_sampling:
        return False, "point lights can only be reached by light sampling"
    return True, ""
