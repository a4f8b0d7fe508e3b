"""The ``Batch``: what one independent renderer run returns.

The renderer protocol is ``render(scene, spp, seed) -> Batch``. A batch is one
run with its own seed; the checks work on batch means, so they assume nothing
about what happens inside a renderer.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Batch", "BatchStack", "BatchError", "stack", "merge_audits"]


class BatchError(ValueError):
    """A batch is malformed (wrong shape, wrong type); the message says how."""


@dataclass(frozen=True)
class Batch:
    """One independent run.

    mean
        (H, W, 3) float64, the per-pixel average of ``spp`` samples; a
        renderer that can see its samples counts non-finite ones in
        ``nonfinite`` and adds them as 0 (any such sample fails the suite).
    second_moment
        (H, W, 3) per-pixel average of squared samples, or None when the
        renderer cannot report it.
    spp, seed, seconds
        samples per pixel, the seed, wall time of the run.
    nonfinite
        number of samples that were NaN or infinite (any channel).
    third_moment
        (H, W, 3) per-pixel average of cubed samples, or None. Lets the
        harness judge how skewed batch means are before trusting t tests.
    """

    mean: np.ndarray
    spp: int
    seed: int
    seconds: float = 0.0
    second_moment: np.ndarray | None = None
    nonfinite: int = 0
    third_moment: np.ndarray | None = None
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        m = np.asarray(self.mean, dtype=np.float64)
        if m.ndim != 3 or m.shape[2] != 3:
            raise BatchError(f"Batch.mean must have shape (H, W, 3), got {m.shape}")
        object.__setattr__(self, "mean", m)
        if self.second_moment is not None:
            s = np.asarray(self.second_moment, dtype=np.float64)
            if s.shape != m.shape:
                raise BatchError(f"Batch.second_moment shape {s.shape} differs from mean shape {m.shape}")
            object.__setattr__(self, "second_moment", s)
        if self.third_moment is not None:
            t3 = np.asarray(self.third_moment, dtype=np.float64)
            if t3.shape != m.shape:
                raise BatchError(f"Batch.third_moment shape {t3.shape} differs from mean shape {m.shape}")
            object.__setattr__(self, "third_moment", t3)
        if isinstance(self.spp, bool) or not isinstance(self.spp, (int, np.integer)) or self.spp < 1:
            raise BatchError(f"Batch.spp must be an integer >= 1, got {self.spp!r}")
        object.__setattr__(self, "spp", int(self.spp))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "nonfinite", int(self.nonfinite))

    @property
    def shape(self) -> tuple[int, int]:
        return self.mean.shape[:2]

    def sample_variance(self) -> np.ndarray | None:
        """Unbiased per-sample variance per pixel from the second moment."""
        if self.second_moment is None or self.spp < 2:
            return None
        v = (self.second_moment - self.mean**2) * (self.spp / (self.spp - 1))
        return np.maximum(v, 0.0)  # rounding can make an exact zero slightly negative


@dataclass(frozen=True)
class BatchStack:
    """B batches of equal shape and spp: the input of every check."""

    means: np.ndarray                 # (B, H, W, 3)
    spp: int
    seeds: tuple
    seconds: np.ndarray               # (B,)
    variances: np.ndarray | None      # (B, H, W, 3) per-sample variance estimates, or None
    nonfinite: int
    skewness: float | None = None     # pooled per-sample skewness over all pixels, when third moments exist
    audit: dict | None = None         # merged sample audits (our tracer's meta "samples"): counts, first, seed
    precision: float | None = None    # the largest unit roundoff of the batches' image formats (None: float64)

    @property
    def n(self) -> int:
        return self.means.shape[0]

    def batch_mean_skewness(self) -> float:
        """|skewness| of batch means, standardised per pixel-channel and pooled
        over the image (for renderers that report no third moments)."""
        x = self.means.reshape(self.n, -1)
        s = x.std(0, ddof=1)
        ok = s > 0
        if not ok.any() or self.n < 3:
            return 0.0
        z = (x[:, ok] - x[:, ok].mean(0)) / s[ok]
        return float(abs(np.mean(z**3)))


def merge_audits(batches) -> dict | None:
    """The batches' sample audits (``meta["samples"]``, see ``estimators.render.SampleAudit``)
    summed, each kind's first occurrence with the seed of its batch; None unless every batch has
    one (an image renderer's, or batches stored before audits existed)."""
    got = [b.meta.get("samples") for b in batches]
    if not got or any(g is None for g in got):
        return None
    counts = {k: sum(int(g["counts"].get(k, 0)) for g in got) for k in got[0]["counts"]}
    first: dict = {}
    for b, g in zip(batches, got):
        for k, (row, col, sample) in g.get("first", {}).items():
            first.setdefault(k, {"seed": b.seed, "row": row, "col": col, "sample": sample})
    return {"counts": counts, "first": first, "huge_above": got[0]["huge_above"]}


def stack(batches) -> BatchStack:
    batches = list(batches)
    if not batches:
        raise BatchError("no batches to stack")
    shapes = {b.mean.shape for b in batches}
    if len(shapes) != 1:
        raise BatchError(f"batches differ in shape: {sorted(shapes)}")
    spps = {b.spp for b in batches}
    if len(spps) != 1:
        raise BatchError(f"batches differ in spp: {sorted(spps)}")
    vs = [b.sample_variance() for b in batches]
    skew = None
    if all(b.third_moment is not None and b.second_moment is not None for b in batches):
        m1 = np.mean([b.mean for b in batches], axis=0)
        m2 = np.mean([b.second_moment for b in batches], axis=0)
        m3 = np.mean([b.third_moment for b in batches], axis=0)
        c2 = np.maximum(m2 - m1**2, 0.0)
        c3 = m3 - 3 * m1 * m2 + 2 * m1**3          # central third moment per pixel-channel
        den = np.sum(c2) ** 1.5
        skew = float(np.abs(np.sum(c3)) / den * np.sqrt(c2.size)) if den > 0 else 0.0
    return BatchStack(
        means=np.stack([b.mean for b in batches]),
        spp=batches[0].spp,
        seeds=tuple(b.seed for b in batches),
        seconds=np.array([b.seconds for b in batches]),
        variances=None if any(v is None for v in vs) else np.stack(vs),
        nonfinite=sum(b.nonfinite for b in batches),
        skewness=skew,
        audit=merge_audits(batches),
        precision=max((b.meta["precision"] for b in batches if isinstance(b.meta.get("precision"), float)), default=None),
    )
