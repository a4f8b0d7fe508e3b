"""Checks of the samples themselves: different seeds give different images, no sample is
non-finite, none negative or absurdly large (per sample where the renderer audits them, else per
pixel value of batch means)."""
from __future__ import annotations

import numpy as np

from ..result import CheckResult

__all__ = ["seed_check", "nonfinite_check", "sample_range_check", "pixel_range"]

def seed_check(means, seeds, reference=None, mask=None, *, name: str = "seeds") -> CheckResult:
    """Different seeds must give different images, unless the image is exact
    (an estimator with zero variance, e.g. any correct one on the mirror
    furnace, repeats itself by right). A renderer that repeats a *wrong or
    noisy* image whatever the seed makes every batch-means test meaningless."""
    distinct_seeds = len(set(seeds))
    x = means.reshape(means.shape[0], -1)
    if not np.all(np.isfinite(x)):
        return CheckResult.skip(name, "cannot compare the seeds' images: they hold NaN or infinite values "
                                      "(the finite check fails)", 0.0)
    same = distinct_seeds > 1 and all(np.array_equal(x[0], x[i]) for i in range(1, len(x)))
    exact = False
    if same and reference is not None:
        m = means[0][mask] if mask is not None else means[0]
        r = reference[mask] if mask is not None else reference
        exact = bool(np.all(np.abs(m - r) <= 1e-4 * np.maximum(np.abs(r), 1e-300)))
    ok = (not same) or exact
    if not same:
        msg = f"{len(x)} batches with {distinct_seeds} seeds differ"
    elif exact:
        msg = f"{len(x)} batches identical across seeds, and exact: a zero-variance estimator"
    elif not np.any(x):
        msg = (f"{len(x)} batches with {distinct_seeds} seeds are all zero where the answer is not: the renderer "
               "renders black whatever the seed")
    else:
        msg = f"{len(x)} batches with {distinct_seeds} seeds are bit-identical: the renderer ignores its seed"
    return CheckResult(name, float(same), 1.0 if ok else 0.0, 0.0, ok, msg)


def _where(first: dict | None) -> str:
    if not first:
        return ""
    at = f"pixel (row {first['row']}, column {first['col']})"
    if first.get("sample") is not None:
        at += f", sample {first['sample']}"
    return f"; the first at {at} of the batch with seed {first['seed']}"


def nonfinite_check(count: int, total: int, *, name: str = "finite", unit: str = "samples",
                    first: dict | None = None) -> CheckResult:
    """Deterministic: every sample (for a renderer that counts them) or pixel value (for one that
    returns images: ``unit='pixel values'``) finite; ``first``: where the first one was
    ({seed, row, col[, sample]})."""
    ok = count == 0
    return CheckResult(name, float(count), 1.0 if ok else 0.0, 0.0, ok,
                       f"{count} of {total} {unit} were NaN or infinite{_where(first)}" if count
                       else f"all {total} {unit} finite", extra={"first": first} if first else {})


def sample_range_check(negative: int, huge: int, total: int, above: float, *, unit: str = "samples",
                       first_negative: dict | None = None, first_huge: dict | None = None,
                       name: str = "sample-range", nonfinite: int = 0,
                       judge_negative: bool = True) -> CheckResult:
    """Deterministic: no sample (or pixel value, for a renderer that returns images) negative --
    radiance and every unbiased estimator of it are non-negative -- and none above ``above``
    (``Scene.absurd_sample``: 1e12 x the scene's largest emission). The statistic is the count
    of both; ``extra`` has each count, its fraction and where the first was. Only finite values
    are judged (``nonfinite`` of the ``total`` are the finite check's): none finite is a SKIP.
    ``judge_negative=False`` (pixel values of an image renderer: a reconstruction filter with
    negative lobes, or noise about a zero answer, makes them legitimately) reports negative values
    without failing on them."""
    finite = total - nonfinite
    if finite <= 0:
        return CheckResult.skip(name, f"no finite {unit} to judge (the finite check fails)", 0.0)
    ok = (negative == 0 or not judge_negative) and huge == 0
    parts = []
    if negative:
        parts.append(f"{negative} of {total} {unit} negative ({negative / total:.2g}){_where(first_negative)}"
                     + ("" if judge_negative else " (reported, not judged: filters with negative lobes make them)"))
    if huge:
        parts.append(f"{huge} of {total} {unit} above {above:.3g} ({huge / total:.2g}){_where(first_huge)}")
    msg = "; ".join(parts) if parts else f"all {finite} finite {unit} in [0, {above:.3g}]"
    return CheckResult(name, float(negative + huge), 1.0 if ok else 0.0, 0.0, ok, msg,
                       extra={"negative": int(negative), "huge": int(huge), "total": int(total), "above": above,
                              "first_negative": first_negative, "first_huge": first_huge})


def pixel_range(means, seeds, above: float) -> tuple:
    """(negative count, huge count, first negative, first huge) over the pixel values of batch
    means (B, H, W, 3): a value counts once per pixel if any channel is out of range."""
    m = np.asarray(means)
    with np.errstate(invalid="ignore"):
        neg = np.isfinite(m).all(-1) & (m < 0).any(-1)
        big = np.isfinite(m).all(-1) & (m > above).any(-1)

    def first(mask):
        if not mask.any():
            return None
        b, r, c = (int(x) for x in np.argwhere(mask)[0])
        return {"seed": int(seeds[b]), "row": r, "col": c}
    return int(neg.sum()), int(big.sum()), first(neg), first(big)
