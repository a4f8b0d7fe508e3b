"""The run store's batch path under changes around it: an index rebuilt or replaced while a store
is kept (its batch rows go on one kept connection, reopened where the file changed), a case name
that would leave the store, a relative store across a chdir (the resolved root is cached per
working directory: a cache that ignored it fails that test, planted), a batch file that is a
symlink out of the store."""
import os

import numpy as np
import pytest

from harness.batch import Batch
from harness.errors import FurnaceError
from harness.store import RunStore


def _batch(k):
    return Batch(mean=np.full((2, 2, 3), float(k)), spp=4, seed=100 + k, seconds=0.01)


def test_batches_after_the_index_is_rebuilt_go_to_the_new_index(tmp_path):
    """A store kept across a rebuild of its index (the old file moved aside, a new one made) writes
    its next batch rows into the new file, not the old one it had open."""
    store = RunStore(tmp_path)
    run = store.create_run("suite", {"seed": 0})
    store.put(run, "case", "main", 0, _batch(0))
    store.rebuild_index()
    store.put(run, "case", "main", 1, _batch(1))
    fresh = RunStore(tmp_path)
    for k in (0, 1):
        b = fresh.get(run, "case", "main", k)
        assert b is not None and b.seed == 100 + k and float(b.mean[0, 0, 0]) == k


def test_batches_after_the_index_is_replaced_by_hand_go_to_the_new_one(tmp_path):
    store = RunStore(tmp_path)
    run = store.create_run("suite", {"seed": 0})
    store.put(run, "case", "main", 0, _batch(0))
    os.replace(store.db_path, tmp_path / "index.old")     # (moved aside by hand)
    RunStore(tmp_path)                                    # a new, empty index
    store.put(run, "case", "main", 1, _batch(1))
    fresh = RunStore(tmp_path)
    assert fresh.get(run, "case", "main", 1) is not None
    assert fresh.get(run, "case", "main", 0) is None      # (its row is in the moved file)


def test_a_case_name_that_would_leave_the_store_is_refused(tmp_path):
    store = RunStore(tmp_path)
    run = store.create_run("suite", {"seed": 0})
    with pytest.raises(FurnaceError, match="outside the run store"):
        store.put(run, "../../../elsewhere", "main", 0, _batch(0))
    assert not (tmp_path.parent / "elsewhere-main-00000.npz").exists()
    store.put(run, "case", "main", 0, _batch(0))          # (the run itself still stores)
    assert RunStore(tmp_path).get(run, "case", "main", 0) is not None


def test_a_relative_store_follows_the_working_directory(tmp_path, monkeypatch):
    """A RunStore with a relative root, kept across a chdir, writes under the new directory."""
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
    monkeypatch.chdir(tmp_path / "a")
    store = RunStore("s")
    run = store.create_run("suite", {"seed": 0}, run_id="r1")
    store.put(run, "case", "main", 0, _batch(0))
    monkeypatch.chdir(tmp_path / "b")
    RunStore("s").create_run("suite", {"seed": 0}, run_id="r1")
    store.put(run, "case", "main", 1, _batch(1))
    assert RunStore(tmp_path / "b" / "s").get("r1", "case", "main", 1) is not None
    assert RunStore(tmp_path / "a" / "s").get("r1", "case", "main", 1) is None


def test_a_batch_file_that_is_a_symlink_out_of_the_store_is_neither_written_nor_read(tmp_path):
    """A batch's path is checked with one lstat where its name is plain and its directory resolved
    once (``RunStore.inside``): a symlink at that name still resolves, and one leading out of the store
    is refused on writing and ignored on reading (the batch is rendered again). Without the lstat,
    planted, both pass through."""
    store = RunStore(tmp_path / "s")
    run = store.create_run("suite", {"seed": 0})
    store.put(run, "case", "main", 0, _batch(0))
    outside = tmp_path / "outside.npz"
    outside.write_bytes((tmp_path / "s" / "batches" / run / "case-main-00000.npz").read_bytes())
    link = tmp_path / "s" / "batches" / run / "case-main-00001.npz"
    link.symlink_to(outside)
    with pytest.raises(FurnaceError, match="outside the run store"):
        store.put(run, "case", "main", 1, _batch(1))
    assert outside.read_bytes() == (tmp_path / "s" / "batches" / run / "case-main-00000.npz").read_bytes()
    # a stored batch whose file was replaced by such a link is not read
    target = tmp_path / "s" / "batches" / run / "case-main-00000.npz"
    target.unlink()
    target.symlink_to(outside)
    assert store.get(run, "case", "main", 0) is None
    assert RunStore(tmp_path / "s").get(run, "case", "main", 0) is None
