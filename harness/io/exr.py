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


def read_exr(path, *, native: bool = False) -> np.ndarray:
    """(H, W, 3) from an EXR with RGB (or R, G, B, or Y) channels: float64, or with ``native`` in
    the file's own precision (half or float: what the values could represent)."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            out = np.asarray(ch["RGB"].pixels)[..., :3]
        elif "RGBA" in ch:
            out = np.asarray(ch["RGBA"].pixels)[..., :3]
        elif all(k in ch for k in "RGB"):
            parts = [np.asarray(ch[k].pixels) for k in "RGB"]
            out = np.stack(parts, axis=-1).astype(np.result_type(*parts))
        elif "Y" in ch:
            y = np.asarray(ch["Y"].pixels)
            out = np.repeat(y[..., None], 3, axis=-1)
        else:
            raise ValueError(f"{path}: no RGB or Y channels (found {sorted(ch)})")
    return out if native else np.asarray(out, dtype=np.float64)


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


def safe_name(text: str, limit: int = 120) -> str:
    """A file name for ``text``: letters, digits, '-', '_', '.'; a long one cut to ``limit``
    characters with a digest of the whole (names stay distinct, and within a file system's 255)."""
    import hashlib
    out = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in text)
    if len(out.encode()) > limit:
        out = out.encode()[:limit - 13].decode(errors="ignore") + "-" + hashlib.sha1(text.encode()).hexdigest()[:12]
    return out
