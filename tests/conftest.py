import os

import pytest

# drjit keeps its kernel cache in $HOME/.drjit; keep tests from touching a user's home.
os.environ.setdefault("DRJIT_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "drjit"))


@pytest.fixture(scope="session")
def mitsuba_scalar():
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    return mi
