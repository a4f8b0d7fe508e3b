"""The report's figures (matplotlib, written as PNG): convergence, efficiency, per-pixel images.

Every figure has a title, axis labels with units and a legend; axes are
logarithmic where the data span decades. Colour maps: sRGB previews are
tone-mapped with colour-science's sRGB encoding (after one exposure for mean
and reference alike); relative error and z-scores use a diverging map with
symmetric limits; per-pixel variance a sequential map with a colour bar.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["convergence_figure", "efficiency_figure", "case_figure", "srgb_preview", "consistency_figure",
           "zmap_pair_figure"]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def srgb_preview(img, exposure_from=None) -> np.ndarray:
    """An (H, W, 3) linear image as 8-bit-ready sRGB in [0, 1]: scaled so that the 99th
    percentile of ``exposure_from`` (default the image) maps to 0.8, clipped, then sRGB-encoded
    by colour-science. NaN (untested pixels) shows as mid grey."""
    import warnings
    with warnings.catch_warnings():
        # colour-science announces, on import, that its SciPy-based features are off: we chose
        # not to need SciPy, and a newcomer's first line of output must not be that warning
        warnings.filterwarnings("ignore", message=".*SciPy.*")
        import colour
    src = np.asarray(img if exposure_from is None else exposure_from, float)
    finite = src[np.isfinite(src)]
    top = float(np.percentile(finite, 99)) if finite.size else 1.0
    k = 0.8 / top if top > 0 else 1.0      # the 99th percentile a little below white: a flat image stays legible
    x = np.asarray(img, float) * k
    bad = ~np.isfinite(x)
    x = np.clip(np.where(bad, 0.0, x), 0.0, 1.0)
    out = np.asarray(colour.cctf_encoding(x, function="sRGB"), float)
    out[np.any(bad, axis=-1)] = 0.5
    return out


def _save(fig, path):
    fig.savefig(path, dpi=110, bbox_inches="tight")
    _plt().close(fig)
    return path


def convergence_figure(scene: dict, path) -> str:
    """Relative RMSE against spp and against seconds, one line per contestant with its band,
    the N^-1/2 guide and any error floor the tests found (mean bias; RMSE floor of the fit)."""
    plt = _plt()
    from matplotlib.ticker import NullFormatter
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    exact = []
    guide_at = None
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    live = [r for r in scene["contestants"] if r.get("rungs")]
    for i, r in enumerate(live):
        col = colours[i % len(colours)]
        if r["variance"]["exact"]:
            exact.append(r["name"])
            continue
        spp = np.array([x["spp"] for x in r["rungs"]], float)
        sec = np.array([x["seconds"] for x in r["rungs"]], float)
        rm = np.array([x["rrmse"] for x in r["rungs"]], float)
        ok = rm > 0
        for ax, xs in zip(axes, (spp, sec)):
            ax.plot(xs[ok], rm[ok], "o-", color=col, label=r["name"], lw=1.4, ms=3)
            ci = [x.get("rrmse_ci") for x in r["rungs"]]
            if all(c is not None for c in ci):
                lo = np.array([max(c[0], 1e-12) for c in ci])
                hi = np.array([c[1] for c in ci])
                ax.fill_between(xs[ok], lo[ok], hi[ok], color=col, alpha=0.18, lw=0)
            if r.get("bias_floor") is not None:
                ax.axhline(abs(r["bias_floor"]), color=col, ls=":", lw=1.2,
                           label=f"mean bias {r['name']} ({r['bias_floor']:+.2%})")
            if r.get("rmse_floor") is not None:
                ax.axhline(r["rmse_floor"], color=col, ls="-.", lw=1.0,
                           label=f"RMSE floor {r['name']} ({r['rmse_floor']:.2g}, convergence fit)")
        if ok.any() and (guide_at is None or rm[ok][0] > guide_at[1]):
            guide_at = (spp[ok][0], rm[ok][0])
    if guide_at is not None:
        n0, r0 = guide_at
        xs = np.array([n0, max(x["spp"] for r in live for x in r["rungs"])], float)
        axes[0].plot(xs, 1.5 * r0 * np.sqrt(n0 / xs), "--", color="0.4", lw=1, label="N^-1/2 guide")
    for ax, xl in zip(axes, ("samples per pixel", "wall time per render (s)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel("relative RMSE")
        ax.grid(True, which="both", alpha=0.25)
        ax.xaxis.set_minor_formatter(NullFormatter())
    axes[0].set_title(f"{scene['scene']}: error against samples")
    axes[1].set_title(f"{scene['scene']}: error against time")
    handles, labels = axes[0].get_legend_handles_labels()
    if exact:
        labels.append("exact (zero variance, not drawn): " + ", ".join(exact))
        handles.append(plt.Line2D([], [], color="none"))
    if handles:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=4, fontsize=8, frameon=False)
    return _save(fig, path)


def consistency_figure(row: dict, path) -> str:
    """A consistency row's bias ladder: each rung's relative bias with its interval (t on its
    batches, at the check's level), the power-law fit c0 + c1 N^-a at the best rate, the band of
    every rate the data allow, the limit c0, the target and the N from which the fit stays
    within it. Linear bias axis (biases are signed), logarithmic N."""
    from harness.stats.distributions import t_isf
    plt = _plt()
    x, fit = row["extra"], row["extra"]["fit"]
    level = fit["band"]["level"]
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    band = fit["band"]
    n = np.array(band["n"], float)
    lo = np.array([np.nan if v is None else v for v in band["lo"]], float)
    hi = np.array([np.nan if v is None else v for v in band["hi"]], float)
    ax.fill_between(n, lo, hi, color="C0", alpha=0.18, lw=0,
                    label=f"{level:.0%} band over the rates allowed ({x['rate_range'][0]:.2f} to {x['rate_range'][1]:.2f})")
    c0, c1, a = fit["c0"], fit["c1"], fit["a"]
    ax.plot(n, c0 + c1 * n ** -a, "-", color="C0", lw=1.4, label=f"fit {c0:+.2g} {c1:+.3g} N^-{a:.2f}")
    spp = np.array([r["spp"] for r in x["rungs"]], float)
    b = np.array([r["bias"] for r in x["rungs"]], float)
    err = np.array([t_isf((1 - level) / 2, max(1, r["batches"] - 1)) * (r["se"] or 0.0) for r in x["rungs"]], float)
    ax.errorbar(spp, b, yerr=err, fmt="o", color="C3", ms=4, capsize=3, label="bias at each rung")
    t = x["target"]
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.axhspan(-t, t, color="C2", alpha=0.08, lw=0, label=f"target +-{t:g}")
    if x.get("n_below_target") and math.isfinite(x["n_below_target"]):
        ax.axvline(x["n_below_target"], color="C2", ls=":", lw=1.0,
                   label=f"|b| < target from N ~ {x['n_below_target']:.3g}")
    ax.set_xscale("log")
    ax.set_xlabel("samples per pixel N (per batch)")
    ax.set_ylabel("relative bias of the image mean")
    ax.set_title(f"{row['case']}: {x.get('verdict', row['status'])}", fontsize=10)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def zmap_pair_figure(name: str, zs: dict, path) -> str:
    """Two runs' z-score maps of one case side by side, on one symmetric scale (``zs``: label ->
    map; a side without images is left out)."""
    plt = _plt()
    live = {k: v for k, v in zs.items() if v is not None}
    fig, axes = plt.subplots(1, max(len(live), 1), figsize=(3.4 * max(len(live), 1), 3.3), squeeze=False)
    finite = [np.nanmax(np.abs(v)) for v in live.values() if np.isfinite(v).any()]
    zl = max([4.0] + [float(x) for x in finite])
    for ax, (label, z) in zip(axes[0], live.items()):
        im = ax.imshow(z, cmap="RdBu_r", vmin=-zl, vmax=zl, interpolation="nearest")
        ax.set_title(f"{label}: z-score", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.suptitle(name, fontsize=10)
    return _save(fig, path)


def efficiency_figure(scene: dict, path) -> str:
    """Efficiency (1 / (variance x seconds per sample)) per contestant with its CI, log axis."""
    plt = _plt()
    from reports.bench import efficiency
    rows = [r for r in scene["contestants"] if efficiency(r) is not None]
    rows.sort(key=lambda r: efficiency(r))
    finite = [efficiency(r) for r in rows if math.isfinite(efficiency(r))]
    fig, ax = plt.subplots(figsize=(6.5, 0.38 * max(len(rows), 2) + 1.1))
    top = max(finite) * 30 if finite else 1.0
    for i, r in enumerate(rows):
        e = efficiency(r)
        if math.isinf(e):
            ax.barh(i, top, color="#9ecae1", hatch="//", edgecolor="#3182bd")
            ax.text(top, i, " exact", va="center", fontsize=8)
            continue
        ci = r["efficiency"].get("ci")
        err = None if not ci else [[e - ci[0]], [ci[1] - e]]
        colour = "#de2d26" if r.get("bias", {}).get("significant") else "#3182bd"
        ax.barh(i, e, color=colour, alpha=0.8, xerr=err, capsize=3, ecolor="black")
    ax.set_yticks(range(len(rows)), [r["name"] for r in rows], fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("efficiency = 1 / (variance per sample x seconds per spp)  [1/s]")
    ax.set_title(f"{scene['scene']}: efficiency, CI at 1 - alpha (red: significant bias)", fontsize=9)
    ax.grid(True, axis="x", which="both", alpha=0.25)
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())
    return _save(fig, path)


def stress_figure(family: dict, path) -> str:
    """One stress family: relative bias with its CI (left) and per-sample variance of the image
    mean (right, log) against the swept parameter, one line per renderer; a failing member is a
    red ring, an inconclusive one hollow. Log x where the values are positive and span 10x."""
    plt = _plt()
    vals = [float(v) for v in family["values"]]
    logx = all(v > 0 for v in vals) and max(vals) / min(vals) >= 10
    if family["members"] and all(m["bias"] is None for m in family["members"]):
        return _stress_samples_figure(plt, family, path)
    fig, (ab, av) = plt.subplots(1, 2, figsize=(10.5, 3.6))
    for k, r in enumerate(family["renderers"]):
        ms = sorted((m for m in family["members"] if m["name"] == r["name"]), key=lambda m: m["value"])
        colour = f"C{k % 10}"
        xb = [m for m in ms if m["bias"] is not None and m["ci"] is not None]
        if xb:
            x = [m["value"] for m in xb]
            y = [m["bias"] for m in xb]
            err = [[m["bias"] - m["ci"][0] for m in xb], [m["ci"][1] - m["bias"] for m in xb]]
            ab.errorbar(x, y, yerr=err, color=colour, marker="o", ms=4, capsize=3, lw=1, label=r["name"])
            for m in xb:
                if m["status"] == "FAIL":
                    ab.plot([m["value"]], [m["bias"]], "o", ms=11, mfc="none", mec="#de2d26", mew=1.6)
                elif m["status"] == "INCONCLUSIVE":
                    ab.plot([m["value"]], [m["bias"]], "o", ms=8, mfc="white", mec=colour)
        xv = [m for m in ms if m["variance"] is not None and m["variance"] > 0]
        if xv:
            av.plot([m["value"] for m in xv], [m["variance"] for m in xv], "o-", color=colour, ms=4, lw=1,
                    label=r["name"])
    ab.axhline(0.0, color="black", lw=0.8)
    ab.set_ylabel("relative bias of the image mean, CI")
    av.set_ylabel("per-sample variance (relative, image mean)")
    if any(line.get_xydata().size for line in av.get_lines()):
        av.set_yscale("log")
    for ax in (ab, av):
        ax.set_xlabel(family["parameter"], fontsize=8)
        if logx:
            ax.set_xscale("log")
        ax.grid(True, which="both", alpha=0.25)
    handles, labels = ab.get_legend_handles_labels()
    if not handles:
        handles, labels = av.get_legend_handles_labels()
    fig.suptitle(f"stress: {family['family']} (red ring: FAIL, hollow: inconclusive)", fontsize=10)
    if handles:
        fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=4, fontsize=7, frameon=False)
    return _save(fig, path)


def _stress_samples_figure(plt, family: dict, path) -> str:
    """A family whose mean is not tested (forced random numbers): per value and renderer, the
    fraction of samples that were non-finite, negative or absurdly large (a bar at the floor
    1e-12 where none was, labelled with the number of samples judged)."""
    names = [r["name"] for r in family["renderers"]]
    vals = list(family["values"])
    fig, ax = plt.subplots(figsize=(10.5, 3.4))
    width = 0.8 / max(len(names), 1)
    floor = 1e-12
    for k, name in enumerate(names):
        for j, v in enumerate(vals):
            m = next((m for m in family["members"] if m["name"] == name and m["value"] == v), None)
            if m is None or not m.get("samples"):
                continue
            fr = m.get("fractions") or {}
            bad = sum(fr.get(x, 0.0) for x in ("nonfinite", "negative", "huge"))
            x = j + (k - (len(names) - 1) / 2) * width
            ax.bar(x, max(bad, floor), width=width * 0.9, bottom=floor / 10, color=f"C{k % 10}",
                   label=name if j == 0 else None, edgecolor="#de2d26" if bad else "none")
            if not bad:
                ax.text(x, floor, f"0/{m['samples']:.0e}", rotation=90, fontsize=6, ha="center", va="bottom")
    ax.set_yscale("log")
    ax.set_ylim(floor / 10, 1.0)
    ax.set_xticks(range(len(vals)), [f"{v:g}" for v in vals])
    ax.set_xlabel(family["parameter"], fontsize=8)
    ax.set_ylabel("fraction of bad samples\n(non-finite, negative, absurd)")
    ax.grid(True, axis="y", which="major", alpha=0.25)
    ax.set_title(f"stress: {family['family']} (the mean is not tested: samples are; 0/N: none of N was bad)",
                 fontsize=9)
    ax.legend(fontsize=7, ncol=3, loc="upper right", frameon=False)
    return _save(fig, path)


def case_figure(name: str, layers: dict, path, flip_map=None, flip_mean=None) -> str:
    """Mean and reference (sRGB previews), relative error, per-pixel variance, z-score map and,
    where given, the FLIP error map of the mean against the reference."""
    plt = _plt()
    from matplotlib.colors import LogNorm
    panels = 6 if flip_map is not None else 5
    fig, axes = plt.subplots(1, panels, figsize=(2.9 * panels, 3.3))
    ref = layers["reference"]
    axes[0].imshow(srgb_preview(layers["mean"], ref), interpolation="nearest")
    axes[0].set_title("mean (sRGB preview)", fontsize=9)
    axes[1].imshow(srgb_preview(ref, ref), interpolation="nearest")
    axes[1].set_title("reference (grey: not exact)", fontsize=9)
    rel = layers["relative_error"]
    if rel.ndim == 3:
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(rel)
            rel = np.where(ok.any(-1), np.where(ok, rel, 0).sum(-1) / np.maximum(ok.sum(-1), 1), np.nan)
    lim = float(np.nanmax(np.abs(rel))) if np.isfinite(rel).any() else 1.0
    lim = max(lim, 1e-6)              # an exact estimator's rounding (1e-16) stays white, not saturated
    im = axes[2].imshow(rel, cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest")
    axes[2].set_title("relative error (channel mean)", fontsize=9)
    fig.colorbar(im, ax=axes[2], fraction=0.046, pad=0.04)
    var = np.nanmean(layers["variance"], axis=-1)
    pos = var[np.isfinite(var) & (var > 0)]
    if pos.size and pos.max() / pos.min() > 100:
        im = axes[3].imshow(np.where(var > 0, var, np.nan), cmap="viridis", norm=LogNorm(pos.min(), pos.max()),
                            interpolation="nearest")
    else:
        im = axes[3].imshow(var, cmap="viridis", interpolation="nearest")
    axes[3].set_title("variance per sample", fontsize=9)
    fig.colorbar(im, ax=axes[3], fraction=0.046, pad=0.04)
    z = layers["z"]
    zl = max(4.0, float(np.nanmax(np.abs(z)))) if np.isfinite(z).any() else 4.0
    im = axes[4].imshow(z, cmap="RdBu_r", vmin=-zl, vmax=zl, interpolation="nearest")
    axes[4].set_title("z-score (t, B-1 df)", fontsize=9)
    fig.colorbar(im, ax=axes[4], fraction=0.046, pad=0.04)
    if flip_map is not None:
        im = axes[5].imshow(flip_map, cmap="magma", vmin=0, vmax=1, interpolation="nearest")
        axes[5].set_title(f"FLIP vs reference (mean {flip_mean:.3g})", fontsize=9)
        fig.colorbar(im, ax=axes[5], fraction=0.046, pad=0.04)
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(name, fontsize=10)
    return _save(fig, path)
