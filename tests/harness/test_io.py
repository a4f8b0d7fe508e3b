"""Multi-layer EXR out and in: channel names other tools read, a round trip, Mitsuba's Bitmap."""
import numpy as np
import pytest

from harness.io.exr import read_layers, write_layers


def _layers(rng):
    return {"mean": rng.random((5, 7, 3)), "variance": rng.random((5, 7, 3)) * 1e-3,
            "z": rng.normal(size=(5, 7)), "reference": np.where(rng.random((5, 7, 3)) < 0.2, np.nan, 1.0)}


def test_round_trip_is_exact_in_float32(tmp_path):
    L = _layers(np.random.default_rng(0))
    back = read_layers(write_layers(tmp_path / "c.exr", L))
    assert set(back) == set(L)
    for k, v in L.items():
        assert back[k].shape == v.shape
        np.testing.assert_array_equal(back[k], v.astype(np.float32).astype(np.float64))   # NaN where NaN


def test_channel_names_are_layer_dot_channel(tmp_path):
    import OpenEXR
    write_layers(tmp_path / "c.exr", _layers(np.random.default_rng(1)))
    with OpenEXR.File(str(tmp_path / "c.exr"), separate_channels=True) as f:
        names = set(f.channels())
    assert {"mean.R", "mean.G", "mean.B", "variance.R", "z.Y", "reference.B"} <= names


def test_bad_layers_are_refused(tmp_path):
    with pytest.raises(ValueError, match="layer 'x'"):
        write_layers(tmp_path / "c.exr", {"x": np.zeros((2, 2, 4))})
    with pytest.raises(ValueError, match="layer 'b'"):
        write_layers(tmp_path / "c.exr", {"a": np.zeros((2, 2)), "b": np.zeros((3, 2))})


@pytest.mark.mitsuba
def test_mitsuba_bitmap_reads_what_we_write(tmp_path, mitsuba_scalar):
    mi = mitsuba_scalar
    L = _layers(np.random.default_rng(2))
    path = write_layers(tmp_path / "c.exr", L)
    bmp = mi.Bitmap(str(path))
    names = [bmp.struct_()[i].name for i in range(bmp.channel_count())]
    assert "mean.R" in names and "z.Y" in names and bmp.channel_count() == 10
    arr = np.array(bmp)
    np.testing.assert_allclose(arr[..., names.index("mean.G")], L["mean"][..., 1], rtol=1e-6)
    np.testing.assert_allclose(arr[..., names.index("z.Y")], L["z"], rtol=1e-6)
    # and the per-layer split Mitsuba offers sees the same layers
    split = dict(bmp.split())
    assert {"mean", "variance", "z", "reference"} <= set(split)
