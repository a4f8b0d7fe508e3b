"""Fixtures shared by the tests (the tests mirror the packages: tests/<package>/...)."""
import os

import pytest

# Property tests draw their examples from a fixed seed, so a CI run is reproducible;
# HYPOTHESIS_PROFILE=explore draws new ones each run (how the overflow in normality() was found).
try:
    from hypothesis import settings as _hypothesis_settings
    _hypothesis_settings.register_profile("furnace", derandomize=True)
    _hypothesis_settings.register_profile("explore", derandomize=False)
    _hypothesis_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "furnace"))
except ImportError:              # (hypothesis is a dev dependency; its tests are skipped without it)
    pass

# The console's width for piped output is $COLUMNS (else reports.console.PIPE_WIDTH); pytest-xdist's
# workers inherit COLUMNS=80, which wraps lines the tests read whole: every test sees the piped default.
os.environ["COLUMNS"] = "160"

# drjit keeps its kernel cache in $HOME/.drjit; keep tests from touching a user's home.
os.environ.setdefault("DRJIT_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "drjit"))


@pytest.fixture(scope="session")
def mitsuba_scalar():
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    return mi


def _render_stack(variant, scene_name, *, B=10, spp=16, size=8, seed0=0, kernel=None, **kw):
    """(catalogue entry, scene at size x size, BatchStack of B batches with seeds seed0, seed0 + 1, ...)
    of a reference variant; with ``kernel``, it is forced and each batch must say it ran."""
    import analytic_scenes as A
    from harness.batch import stack
    from harness.renderers.reference import ReferenceRenderer
    e = A.get(scene_name)
    s = e.scene(size, size)
    if kernel is not None:
        kw["kernel"] = kernel
    r = ReferenceRenderer(variant, **kw)
    batches = [r.render(s, spp, seed0 + k) for k in range(B)]
    if kernel is not None:
        assert all(b.meta["kernel"] == kernel for b in batches)
    return e, s, stack(batches)


@pytest.fixture(scope="session")
def render_stack():
    """``render_stack(variant, scene, B=, spp=, size=, seed0=, kernel=, **options)`` ->
    (entry, scene, BatchStack): B independent batches of our tracer."""
    return _render_stack
