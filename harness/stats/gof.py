"""Chi-square goodness of fit over a domain (interval, square, sphere).

A domain has ``bounds`` in its own coordinates and maps ``to_coords`` (a
sample in its natural space -> coordinates) with ``density_factor`` (the
Jacobian turning the sample's natural pdf into a density over coordinates).
The sphere uses (z, phi), an equal-area map, so a solid-angle pdf is already
a density over coordinates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import distributions as D
from .result import CheckResult

__all__ = ["Interval", "Square", "SphereDomain", "chi2_gof", "sidak_level", "write_tables"]


@dataclass(frozen=True)
class Interval:
    lo: float = 0.0
    hi: float = 1.0
    dims = 1

    @property
    def bounds(self):
        return ((self.lo, self.hi),)

    def to_coords(self, x):
        return np.asarray(x, float).reshape(-1, 1)

    def from_coords(self, c):
        return c[:, 0]


@dataclass(frozen=True)
class Square:
    lo: tuple = (0.0, 0.0)
    hi: tuple = (1.0, 1.0)
    dims = 2

    @property
    def bounds(self):
        return ((self.lo[0], self.hi[0]), (self.lo[1], self.hi[1]))

    def to_coords(self, x):
        return np.asarray(x, float).reshape(-1, 2)

    def from_coords(self, c):
        return c


@dataclass(frozen=True)
class SphereDomain:
    """Unit directions, coordinates (z, phi) in [-1, 1] x [-pi, pi]: d omega = dz dphi."""
    dims = 2

    @property
    def bounds(self):
        return ((-1.0, 1.0), (-math.pi, math.pi))

    def to_coords(self, w):
        w = np.asarray(w, float).reshape(-1, 3)
        return np.stack([np.clip(w[:, 2], -1, 1), np.arctan2(w[:, 1], w[:, 0])], axis=1)

    def from_coords(self, c):
        z, phi = c[:, 0], c[:, 1]
        r = np.sqrt(np.maximum(0.0, 1 - z * z))
        return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def sidak_level(alpha: float, test_count: int) -> float:
    """The level of each of ``test_count`` tests that keeps their family-wise rate at ``alpha`` (Sidak)."""
    if isinstance(test_count, bool) or not isinstance(test_count, int) or test_count < 1:
        raise ValueError(f"test_count must be an integer >= 1, got {test_count!r}")
    return 1.0 - (1.0 - alpha) ** (1.0 / test_count)


def chi2_gof(samples, pdf, domain, alpha: float, *, res: int | tuple = 32, quad: int = 5,
             name: str = "chi2-gof", min_expected: float = 5.0, test_count: int = 1) -> CheckResult:
    """Pearson chi-square of a sampler's histogram against its pdf.

    ``pdf`` takes points in the domain's natural space (as ``from_coords``
    returns) and gives the density in that space's measure (per unit length,
    area or steradian). Expected counts per cell are N times the cell integral
    of the pdf (Gauss-Legendre, ``quad`` nodes per axis). Cells with expected
    count below ``min_expected`` are pooled into one; a sample landing where
    the pdf integrates to zero fails outright.

    ``alpha`` is the family-wise rate of ``test_count`` such tests (as Mitsuba's
    ``ChiSquareTest`` takes its test count): each is decided at the Sidak level
    :func:`sidak_level`. The result's ``maps`` hold the tables, ``observed`` and
    ``expected`` counts per cell (:func:`write_tables` writes them where a test fails)."""
    alpha = sidak_level(alpha, test_count)
    c = domain.to_coords(samples)
    n = len(c)
    b = domain.bounds
    dims = len(b)
    res = (res,) * dims if np.isscalar(res) else tuple(res)
    edges = [np.linspace(lo, hi, r + 1) for (lo, hi), r in zip(b, res)]
    obs, _ = np.histogramdd(c, bins=edges)
    x, w = np.polynomial.legendre.leggauss(quad)
    x, w = 0.5 * (x + 1), 0.5 * w
    grids = []
    for e in edges:
        a, h = e[:-1], np.diff(e)
        grids.append(((a[:, None] + h[:, None] * x[None, :]).ravel(), (h[:, None] * w[None, :]).ravel()))
    if dims == 1:
        pts = grids[0][0][:, None]
        vals = np.asarray(pdf(domain.from_coords(pts)), float) * grids[0][1]
        expected = vals.reshape(res[0], quad).sum(1) * n
    else:
        g0, g1 = grids
        P0, P1 = np.meshgrid(g0[0], g1[0], indexing="ij")
        W = np.outer(g0[1], g1[1])
        vals = np.asarray(pdf(domain.from_coords(np.stack([P0.ravel(), P1.ravel()], 1))), float).reshape(P0.shape) * W
        expected = vals.reshape(res[0], quad, res[1], quad).sum(axis=(1, 3)) * n
    tables = {"observed": obs.reshape(res), "expected": expected.reshape(res)}
    obs, expected = obs.ravel(), expected.ravel()
    impossible = (expected <= 0) & (obs > 0)
    if impossible.any():
        k = int(obs[impossible].sum())
        return CheckResult(name, math.inf, 0.0, alpha, False, f"{k} samples fell where the pdf is zero", maps=tables)
    small = expected < min_expected
    o = np.concatenate([obs[~small], [obs[small].sum()]]) if small.any() else obs
    e = np.concatenate([expected[~small], [expected[small].sum()]]) if small.any() else expected
    keep = e > 0
    o, e = o[keep], e[keep]
    chi = float(np.sum((o - e) ** 2 / e))
    dof = len(e) - 1
    total_e = expected.sum()
    p = float(D.chi2_sf(chi, dof)) if dof > 0 else 1.0
    msg = f"chi^2 = {chi:.4g} on {dof} dof ({int(small.sum())} cells pooled); pdf integrates to {total_e / n:.6f}"
    return CheckResult(name, chi, p, alpha, p > alpha, msg, dof=dof, maps=tables)


def write_tables(result: CheckResult, path) -> str:
    """The chi-square's tables (observed and expected counts per cell, and their difference), as
    text in ``path``, so that a failure can be looked at (Mitsuba's ``_dump_tables``). Returns the
    path written."""
    from pathlib import Path
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    obs, exp = np.atleast_2d(result.maps["observed"]), np.atleast_2d(result.maps["expected"])
    with p.open("w") as f:
        f.write(f"# {result.name}: {result.message}; p = {result.p_value:.3g} at level {result.alpha:.3g}\n")
        for title, t in (("expected", exp), ("observed", obs), ("observed - expected", obs - exp)):
            f.write(f"\n# {title} ({t.shape[0]} x {t.shape[1]} cells)\n")
            np.savetxt(f, t, fmt="%.6g")
    return str(p)
