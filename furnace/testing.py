"""Assertions for a renderer's own test suite (the pytest plugin's companions).

    from furnace.testing import assert_unbiased, assert_converges, assert_variance

    def test_my_renderer_is_unbiased(furnace_scene, furnace_store):
        assert_unbiased(my_render, furnace_scene, store=furnace_store)

Each runs the harness's checks (the same plan, Holm over the checks of the call,
INCONCLUSIVE where the test could not have seen ``target_bias``) and raises
``AssertionError`` whose message names every row that did not pass: the
statistic, the p-value (raw and Holm), the bias with its confidence interval, the
detectable bias, and where the z-map and the case's EXR were written. An
INCONCLUSIVE row fails the assertion too (``inconclusive="skip"`` skips the test
instead): a check that could not have seen the bias is not evidence that there is
none.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["assert_unbiased", "assert_converges", "assert_variance", "FurnaceAssertionError"]


class FurnaceAssertionError(AssertionError):
    """A furnace check did not pass; ``validation`` holds the whole verdict."""

    def __init__(self, message: str, validation=None):
        super().__init__(message)
        self.validation = validation


def _judge(v, what: str, inconclusive: str):
    rows = [r for r in v.rows if r.status in ("FAIL", "INCONCLUSIVE")]
    if v.passed and not v.inconclusive() and v.verified:
        return v
    from .api import row_text
    fails = [r for r in rows if r.status == "FAIL"]
    if not fails and v.verified and inconclusive == "skip":
        import pytest
        pytest.skip(f"{what}: inconclusive: " + "; ".join(r.reason for r in rows))
    lines = [f"{what}: " + ("FAILED" if fails else "INCONCLUSIVE" if v.verified else "nothing was verified")]
    lines += ["  " + row_text(r) for r in rows]
    if not v.verified:
        lines += ["  " + row_text(r) for r in v.rows if r.status == "SKIP"]
    for case, path in sorted(v.verdict.images.items()):
        if any(r.case == case for r in rows):
            lines.append(f"  images of {case} (mean, reference, relative error, variance, z): {path}")
    lines.append(f"  run {v.run_id} in {v.store.root} ('furnace report {v.run_id} --store {v.store.root} -o DIR')")
    raise FurnaceAssertionError("\n".join(lines), v)


def _options(kw: dict) -> tuple[dict, str]:
    inconclusive = kw.pop("inconclusive", "fail")
    if inconclusive not in ("fail", "skip"):
        raise ValueError(f"inconclusive must be 'fail' or 'skip', got {inconclusive!r}")
    return kw, inconclusive


def assert_unbiased(renderer, scene, **kw):
    """The image mean (and, with ``independent_pixels=True``, every pixel) of ``renderer`` on
    ``scene`` (a catalogue name or a Scene: then against our tracer) agrees with the closed form.
    Keywords: those of :func:`furnace.validate` (alpha, target_bias, tolerance, store, seed,
    profile, name, independent_pixels, against, workers, executor) and ``inconclusive``."""
    from .api import validate
    kw, inc = _options(kw)
    v = validate(renderer, [scene], checks=("unbiased", "pixels"), **kw)
    return _judge(v, f"assert_unbiased on {_label(scene)}", inc)


def assert_converges(renderer, scene, **kw):
    """The error of ``renderer`` on ``scene`` falls as N^-1/2 (the convergence check: RMSE at four
    sample counts, a fitted slope tested against -1/2), and its mean is unbiased."""
    from .api import validate
    kw, inc = _options(kw)
    v = validate(renderer, [scene], checks=("unbiased", "convergence"), **kw)
    return _judge(v, f"assert_converges on {_label(scene)}", inc)


def assert_variance(renderer, scene, expected, *, alpha: float = 0.01, batches: int = 16, spp: int = 64,
                    seed: int = 0, size: int = 12):
    """The per-sample variance of ``renderer`` on ``scene`` is what theory says. ``expected``: the
    name of one of our estimators whose closed-form variance the catalogue has on this scene
    (``analytic_scenes.get(scene).variances``; the renderer claims to implement that estimator),
    a number (every pixel, every channel) or an (H, W, 3) array at ``size`` x ``size``. The
    renderer must return :class:`harness.Batch` objects with ``second_moment`` (per-sample
    moments; batch means alone cannot give a distribution-free variance test). ``batches``
    batches of ``spp`` are rendered; the per-batch variance ratio is t-tested against 1."""
    import analytic_scenes as A
    from harness.errors import FurnaceError
    from harness.renderers import RendererSpec, make_renderer, object_spec
    from harness.runner import batch_seeds
    from harness.stats import checks
    from harness.batch import stack
    if not isinstance(scene, str):
        raise FurnaceError("assert_variance needs a catalogue scene name (a closed-form variance)")
    e = A.get(scene)
    sc = e.scene(size, size)
    ref = e.reference(sc)
    if isinstance(expected, str):
        sig = e.variance(expected, sc)
        if sig is None:
            raise FurnaceError(f"{scene} has no closed-form variance for {expected!r}; known: "
                               f"{', '.join(e.variances) or 'none'}")
    else:
        sig = np.broadcast_to(np.asarray(expected, float), ref.value.shape).copy()
    spec = RendererSpec.parse(renderer) if isinstance(renderer, str) else object_spec(renderer)
    r = make_renderer(spec)
    got = [r.render(sc, spp, sd) for sd in batch_seeds(seed, f"variance/{scene}/{spec.text}", "main", batches)]
    st = stack(got)
    if st.variances is None:
        raise FurnaceAssertionError(f"assert_variance on {scene}: the renderer reports no per-sample moments; return "
                                    "harness.Batch(mean=..., spp=..., seed=..., second_moment=...) from render")
    if not np.any(sig[ref.mask] > 0):
        res = checks.zero_variance(st.means, st.variances, ref.value, ref.mask)
    else:
        res = checks.variance_test(st.variances, sig, ref.mask, alpha)
    if not res.passed:
        lo, hi = res.ci if res.ci is not None else (math.nan, math.nan)
        raise FurnaceAssertionError(
            f"assert_variance on {scene} against {expected if isinstance(expected, str) else 'the given variance'}: "
            f"FAILED: {res.name}: statistic {res.statistic:.4g}, p {res.p_value:.3g} (alpha {alpha:g}); variance / "
            f"theory - 1 = {res.bias if res.bias is not None else math.nan:+.3g} [{lo:+.3g}, {hi:+.3g}] over "
            f"{batches} batches of {spp} spp; {res.message}")
    return res


def _label(scene) -> str:
    return scene if isinstance(scene, str) else "a user scene"
