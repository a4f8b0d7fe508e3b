"""The order the tests run in on several workers (tests/conftest.py): each worker's share is what
pytest-xdist's worksteal scheduler deals it, the long tests start first and are spread over the
shares, and every test runs once."""
import importlib.util
import json
from pathlib import Path

_spec = importlib.util.spec_from_file_location("_furnace_test_conftest", Path(__file__).with_name("conftest.py"))
conftest = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(conftest)


def test_each_test_runs_once_in_shares_of_the_sizes_xdist_deals():
    seconds = [0.0, 50.0, 0.0, 4.0, 120.0, 0.0, 100.0, 3.0, 0.0, 0.0, 0.0]
    for workers in (2, 3, 4):
        out = conftest.shares(seconds, workers)
        assert sorted(i for s in out for i in s) == list(range(len(seconds)))
        left, sizes = len(seconds), []
        for w in range(workers):                 # xdist: len(pending) // nodes_remaining, node by node
            sizes.append(left // (workers - w))
            left -= sizes[-1]
        assert [len(s) for s in out] == sizes


def test_the_long_tests_start_first_on_the_least_loaded_share():
    seconds = [0.0, 50.0, 0.0, 4.0, 120.0, 0.0, 100.0, 3.0, 0.0, 0.0, 0.0]
    a, b = conftest.shares(seconds, 2)
    assert a[:3] == [4, 3, 7] and b[:2] == [6, 1]      # 120 | 100, then 50 onto 100, 4 and 3 onto 120
    # the others follow in collection order (a module's tests stay together), share after share
    rest = [i for i in a + b if seconds[i] < conftest.HEAVY_SECONDS]
    assert rest == [0, 2, 5, 8, 9, 10]


def test_the_recorded_durations_name_tests_that_exist():
    """A renamed test leaves a stale entry that only balances worse; this keeps the file honest."""
    known = json.loads(Path(__file__).with_name("durations.json").read_text())
    root = Path(__file__).parents[1]
    for nodeid in known:
        path, _, name = nodeid.partition("::")
        assert (root / path).is_file(), nodeid
        assert f"def {name.split('[')[0]}(" in (root / path).read_text(), nodeid
