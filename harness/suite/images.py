"""Per-case images of a run: what the report and other tools look at.

For every case the suite judged, one multi-layer EXR: ``mean`` (all main
batches), ``reference`` (the closed form; NaN where it is not exact),
``relative_error`` ((mean - reference) / reference), ``variance`` (per-sample,
per pixel: from the renderer's moments, else spp x the batch means' variance)
and ``z`` (per pixel, the channel sum's error over its standard error from the
batch means, which any renderer has; NaN where untested).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.exr import safe_name, write_layers

__all__ = ["case_layers", "write_case_images", "safe_name"]


def case_layers(st, ref) -> dict:
    mean = st.means.mean(0)
    B = st.n
    if st.variances is not None:
        var = st.variances.mean(0)
    elif B > 1:
        var = st.means.var(0, ddof=1) * st.spp
    else:
        var = np.full_like(mean, np.nan)
    r = np.where(ref.mask[..., None], ref.value, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(r > 0, (mean - r) / r, np.nan)
        s = st.means.sum(-1)                                   # (B, H, W)
        se = s.std(0, ddof=1) / np.sqrt(B) if B > 1 else np.full(s.shape[1:], np.nan)
        diff = s.mean(0) - r.sum(-1)
        z = np.where(se > 0, diff / se, np.where(np.abs(diff) <= 1e-12 * np.abs(r.sum(-1)), 0.0, np.nan))
    z = np.where(ref.mask, z, np.nan)
    return {"mean": mean, "reference": r, "relative_error": rel, "variance": var, "z": z}


def write_case_images(cases, stacks: dict, refs: dict, out_dir) -> dict:
    """One EXR per judged case in ``out_dir``; returns {case name: path}."""
    out = {}
    d = Path(out_dir)
    for c in cases:
        st = stacks.get(c.key)
        if st is None or c.key not in refs:
            continue
        d.mkdir(parents=True, exist_ok=True)
        out[c.name] = str(write_layers(d / f"{safe_name(c.name)}.exr", case_layers(st, refs[c.key][1])))
    return out
