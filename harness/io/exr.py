"""EXR images (OpenEXR): read by the command adapter, written for batch means, references and z-score maps."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def write_exr(path, image) -> Path:
    """Write an (H, W, 3) or (H, W) float image as a 32-bit float EXR."""
    import OpenEXR
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 2:
        channels = {"Y": np.ascontiguousarray(img)}
    else:
        channels = {"RGB": np.ascontiguousarray(img[..., :3])}
    path = Path(path)
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, channels) as f:
        f.write(str(path))
    return path


def read_exr(path) -> np.ndarray:
    """(H, W, 3) float64 from an EXR with RGB (or R, G, B, or Y) channels."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            return np.asarray(ch["RGB"].pixels, dtype=np.float64)[..., :3]
        if "RGBA" in ch:
            return np.asarray(ch["RGBA"].pixels, dtype=np.float64)[..., :3]
        if all(k in ch for k in "RGB"):
            return np.stack([np.asarray(ch[k].pixels, dtype=np.float64) for k in "RGB"], axis=-1)
        if "Y" in ch:
            y = np.asarray(ch["Y"].pixels, dtype=np.float64)
            return np.repeat(y[..., None], 3, axis=-1)
        raise ValueError(f"{path}: no RGB or Y channels (found {sorted(ch)})")


def write_zmap(z, path) -> Path:
    """z-score map (H, W) as a single-channel EXR; NaN where untested."""
    return write_exr(path, np.asarray(z, dtype=np.float32))


def write_layers(path, layers: dict) -> Path:
    """A multi-layer 32-bit float EXR: an (H, W, 3) layer ``name`` becomes channels ``name.R``,
    ``name.G``, ``name.B``; an (H, W) layer the channel ``name.Y`` (the names other tools read:
    Nuke, Blender, OpenImageIO, Mitsuba's Bitmap)."""
    import OpenEXR
    channels = {}
    shape = None
    for name, img in layers.items():
        a = np.asarray(img, dtype=np.float32)
        if a.ndim == 3 and a.shape[2] == 3:
            for i, c in enumerate("RGB"):
                channels[f"{name}.{c}"] = np.ascontiguousarray(a[..., i])
        elif a.ndim == 2:
            channels[f"{name}.Y"] = np.ascontiguousarray(a)
        else:
            raise ValueError(f"layer {name!r}: expected (H, W) or (H, W, 3), got {a.shape}")
        if shape is not None and a.shape[:2] != shape:
            raise ValueError(f"layer {name!r} is {a.shape[:2]}, the others {shape}")
        shape = a.shape[:2]
    path = Path(path)
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, channels) as f:
        f.write(str(path))
    return path


def read_layers(path) -> dict:
    """The layers of :func:`write_layers`: name -> (H, W, 3) or (H, W) float64."""
    import OpenEXR
    with OpenEXR.File(str(path), separate_channels=True) as f:
        ch = {k: np.asarray(v.pixels, dtype=np.float64) for k, v in f.channels().items()}
    out: dict = {}
    names = dict.fromkeys(k.rpartition(".")[0] for k in ch if "." in k)
    for n in names:
        if all(f"{n}.{c}" in ch for c in "RGB"):
            out[n] = np.stack([ch[f"{n}.{c}"] for c in "RGB"], axis=-1)
        elif f"{n}.Y" in ch:
            out[n] = ch[f"{n}.Y"]
    return out
