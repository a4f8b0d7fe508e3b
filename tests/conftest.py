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

# One BLAS thread per test process: pytest-xdist already runs a test on every core, and OpenBLAS's
# own threads on top fight for them (a filter test's matrix products take 5.4 s alone, 9.9 s beside
# one busy process with OpenBLAS's default threads and 5.3 s with one; 76-83 s in one default run).
# Set before NumPy is first imported (nothing imports it before this file), and inherited by the
# workers and by the renderers the tests start (whose own thread pools it does not touch).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# The console's width for piped output is $COLUMNS (else reports.console.PIPE_WIDTH); pytest-xdist's
# workers inherit COLUMNS=80, which wraps lines the tests read whole: every test sees the piped default.
os.environ["COLUMNS"] = "160"

# A shell without job control starts a background command (`pytest ... &` in a script) with SIGINT
# ignored, and a Python started so installs no KeyboardInterrupt handler, nor do the processes it
# starts: the tests that interrupt a run with SIGINT then see nothing arrive (two failed so here).
# The tests take SIGINT back; an ignored SIGINT is not a caught one, so each process this one
# starts (pytest-xdist's workers, the furnace commands the tests run) gets SIGINT's default again.
import signal as _signal

if _signal.getsignal(_signal.SIGINT) == _signal.SIG_IGN:
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)

# drjit keeps its kernel cache in $HOME/.drjit, and furnace its albedo tables in ~/.cache/furnace;
# keep tests from touching a user's home.
os.environ.setdefault("DRJIT_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "drjit"))
os.environ.setdefault("FURNACE_CACHE", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "furnace"))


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



# -- the order the tests run in on several workers ------------------------------------------------
# pytest-xdist (--dist worksteal) hands each worker a contiguous share of the collection and lets an
# idle worker steal the tail of another's queue. In collection order a 120-s test can start last and
# leave the other core idle for minutes (the slow run on 2 cores: 14% of its worker time idle). So the
# tests that took HEAVY_SECONDS or more (tests/durations.json: each test's call, without its
# fixtures' setup) are dealt first, longest first, each onto the least loaded share; the rest follow
# in collection order (a module's tests stay together and share their module-scoped fixtures), and
# what is left to steal at the end is short. The order changes no test: a stale or missing file only
# balances the shares worse. Refresh it with ``python -m pytest --record-durations`` (then with
# ``-m slow``).
_DURATIONS = os.path.join(os.path.dirname(__file__), "durations.json")
HEAVY_SECONDS = 3.0


def pytest_addoption(parser):
    parser.addoption("--record-durations", action="store_true",
                     help="merge this run's heavy tests' seconds into tests/durations.json (the order the tests "
                          "run in on several workers)")


def _recorded() -> dict:
    import json
    try:
        with open(_DURATIONS) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def shares(seconds: list, workers: int) -> list:
    """Indices of the tests for each of ``workers``, in the order each runs them: the shares xdist's
    worksteal scheduler deals (contiguous, len // workers tests each, the remainder to the last),
    the heavy tests (``seconds`` >= HEAVY_SECONDS) first, longest first, each onto the least loaded
    share with room; then the others in their order, share after share."""
    sizes, left = [], len(seconds)
    for w in range(workers):
        sizes.append(left // (workers - w))
        left -= sizes[-1]
    out, load = [[] for _ in sizes], [0.0] * workers
    heavy = sorted((i for i, s in enumerate(seconds) if s >= HEAVY_SECONDS), key=lambda i: -seconds[i])
    for i in heavy:
        w = min((w for w in range(workers) if len(out[w]) < sizes[w]), key=lambda w: load[w])
        out[w].append(i)
        load[w] += seconds[i]
    taken, w = set(heavy), 0
    for i in range(len(seconds)):
        if i in taken:
            continue
        while len(out[w]) >= sizes[w]:
            w += 1
        out[w].append(i)
    return out


@pytest.hookimpl(trylast=True)           # after -m has deselected: the shares are of what runs
def pytest_collection_modifyitems(config, items):
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if workers < 2 or len(items) < 2:
        return
    known = _recorded()
    order = shares([float(known.get(it.nodeid, 0.0)) for it in items], workers)
    items[:] = [items[i] for share in order for i in share]


_seconds: dict = {}


def pytest_runtest_logreport(report):
    if report.when == "call":
        _seconds[report.nodeid] = report.duration


def pytest_sessionfinish(session):
    if not session.config.getoption("record_durations") or os.environ.get("PYTEST_XDIST_WORKER"):
        return
    import json
    known = _recorded()
    for k, v in _seconds.items():
        if v >= HEAVY_SECONDS:
            known[k] = round(v, 1)
        else:
            known.pop(k, None)
    with open(_DURATIONS, "w") as f:
        json.dump(dict(sorted(known.items())), f, indent=0)
        f.write("\n")
