"""The directional-albedo tables kept on disk: a kept table is the computed one to the bit, and one
that is missing, truncated, edited or of another grid is computed again, never trusted."""
from pathlib import Path

import numpy as np
import pytest

from analytic_scenes import closed_forms as cf

# a small grid (n = 65: 64 uniform steps and the grazing ones) keeps each computation ~0.05 s
KIND, ALPHA, N = "ggx-correlated", 0.3, 65


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(cf.TABLE_CACHE, str(tmp_path / "cache"))
    cf.albedo_table.cache_clear()
    yield tmp_path / "cache"
    cf.albedo_table.cache_clear()


def _computed():
    mu = np.unique(np.concatenate([np.linspace(0.0, 1.0, N)[1:], np.geomspace(1e-7, 1e-2, 161)]))
    return mu, cf.ggx_albedo(mu, ALPHA, shadowing="correlated")


def test_a_kept_table_is_the_computed_one_to_the_bit_and_is_read_back(cache, monkeypatch):
    mu, a = _computed()
    got_mu, got_a = cf.albedo_table(KIND, ALPHA, N)
    assert np.array_equal(got_mu, mu) and np.array_equal(got_a, a)
    files = list(cache.glob("albedo-*.npz"))
    assert len(files) == 1 and not list(cache.glob("*.tmp"))
    # read back: no quadrature runs
    cf.albedo_table.cache_clear()
    calls = []
    monkeypatch.setattr(cf, "ggx_albedo", lambda *a, **k: calls.append(1) or np.zeros(len(mu)))
    again = cf.albedo_table(KIND, ALPHA, N)[1]
    assert calls == [] and np.array_equal(again, a)


@pytest.mark.parametrize("damage", ["truncated", "edited", "other grid", "not an npz"])
def test_a_damaged_or_foreign_table_is_computed_again(cache, damage):
    mu, a = _computed()
    cf.albedo_table(KIND, ALPHA, N)
    (path,) = cache.glob("albedo-*.npz")
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[:300])
    elif damage == "edited":
        with np.load(path) as z:
            sha = str(z["sha"][()])
        bad = a.copy()
        bad[7] *= 1.01                                   # a 1% error in one entry, the old checksum kept
        np.savez(path, mu=mu, a=bad, sha=np.array(sha))
    elif damage == "other grid":
        other = a * 0.9                                  # whole and unedited, but of another grid
        np.savez(path, mu=mu * 0.5, a=other, sha=np.array(cf._digest(other)))
    else:
        path.write_text("not a table")
    cf.albedo_table.cache_clear()
    got = cf.albedo_table(KIND, ALPHA, N)[1]
    assert np.array_equal(got, a)
    # and the file is whole again
    cf.albedo_table.cache_clear()
    assert cf._read_table(path, mu) is not None


def test_off_keeps_nothing_and_an_unwritable_directory_is_no_error(tmp_path, monkeypatch):
    monkeypatch.setenv(cf.TABLE_CACHE, "off")
    cf.albedo_table.cache_clear()
    try:
        mu, a = _computed()
        assert np.array_equal(cf.albedo_table(KIND, ALPHA, N)[1], a)
        assert cf._table_file(KIND, ALPHA, N) is None
        blocker = tmp_path / "file"
        blocker.write_text("")
        monkeypatch.setenv(cf.TABLE_CACHE, str(blocker / "below-a-file"))   # mkdir fails: no table kept
        cf.albedo_table.cache_clear()
        assert np.array_equal(cf.albedo_table(KIND, ALPHA, N)[1], a)
    finally:
        cf.albedo_table.cache_clear()


def test_the_key_names_the_code(cache, tmp_path, monkeypatch):
    """Another source of this module is another file name: a table kept by other code is not read."""
    p = cf._table_file(KIND, ALPHA, N)
    assert cf._code_key() in p.name and float(ALPHA).hex() in p.name and f"-{N}-" in p.name
    edited = tmp_path / "closed_forms.py"
    edited.write_bytes(Path(cf.__file__).read_bytes() + b"# edited\n")
    with monkeypatch.context() as m:
        m.setattr(cf, "__file__", str(edited))
        cf._code_key.cache_clear()
        try:
            assert cf._table_file(KIND, ALPHA, N) != p
        finally:
            cf._code_key.cache_clear()
    assert cf._table_file(KIND, ALPHA, N) == p
