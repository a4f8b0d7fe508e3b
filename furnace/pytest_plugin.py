"""furnace's pytest plugin, registered by installing furnace (entry point ``pytest11``).

Fixtures:

``furnace_scene``
    a catalogue scene's name; a test that asks for it runs once per scene (ids = the scene
    names). ``@pytest.mark.furnace_scenes("closed-furnace-0.9", ...)`` chooses the scenes of
    one test, ``--furnace-scenes a,b`` (or the ini option ``furnace_scenes``) of the session;
    default: every catalogue scene.
``furnace_store``
    a run store for the session under pytest's temporary directory (z-maps and EXRs of
    failing checks are written there; the assertion's message names them).

Assertions: :mod:`furnace.testing` (``assert_unbiased``, ``assert_converges``,
``assert_variance``). Nothing of furnace is imported until a test uses a fixture.
"""
from __future__ import annotations

import pytest


def pytest_addoption(parser):
    g = parser.getgroup("furnace", "furnace: renderer validation")
    g.addoption("--furnace-scenes", default=None, metavar="NAMES",
                help="comma-separated catalogue scenes for the furnace_scene fixture (default: all)")
    parser.addini("furnace_scenes", "catalogue scenes for the furnace_scene fixture (default: all)", type="args")


def pytest_configure(config):
    config.addinivalue_line("markers", "furnace_scenes(*names): the catalogue scenes a test's furnace_scene "
                                       "fixture runs over")


def _scenes(metafunc) -> list:
    import analytic_scenes as A
    m = metafunc.definition.get_closest_marker("furnace_scenes")
    if m is not None and m.args:
        names = list(m.args)
    else:
        opt = metafunc.config.getoption("furnace_scenes")
        names = [s for s in opt.split(",") if s] if opt else list(metafunc.config.getini("furnace_scenes"))
    names = names or A.names()
    for n in names:
        A.get(n)                  # an unknown name fails collection with the close matches
    return names


def pytest_generate_tests(metafunc):
    if "furnace_scene" in metafunc.fixturenames:
        names = _scenes(metafunc)
        metafunc.parametrize("furnace_scene", names, ids=names, indirect=True)


@pytest.fixture
def furnace_scene(request):
    """The catalogue scene's name (``analytic_scenes.get(name).scene()`` builds it)."""
    return request.param


@pytest.fixture(scope="session")
def furnace_store(tmp_path_factory):
    """A run store for the session (under pytest's basetemp)."""
    return str(tmp_path_factory.mktemp("furnace-store"))
