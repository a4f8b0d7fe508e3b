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
