"""Multiple comparisons: Holm-Bonferroni and Sidak (family-wise error), and
Benjamini-Hochberg (false discovery rate, for per-pixel maps)."""
from __future__ import annotations

import numpy as np

__all__ = ["holm", "sidak", "benjamini_hochberg"]


def holm(p_values, alpha: float):
    """Holm's step-down procedure. Returns (reject mask, adjusted p-values);
    controls the family-wise error rate at alpha under any dependence."""
    p = np.asarray(p_values, dtype=float)
    m = p.size
    if m == 0:
        return np.zeros(0, bool), np.zeros(0)
    order = np.argsort(p, kind="stable")
    adj_sorted = np.maximum.accumulate(np.minimum(1.0, (m - np.arange(m)) * p[order]))
    adj = np.empty(m)
    adj[order] = adj_sorted
    return adj <= alpha, adj


def sidak(p_min: float, m: int) -> float:
    """Family p-value of the smallest of m independent p-values: 1 - (1 - p)^m,
    computed without cancellation."""
    p_min = float(p_min)
    if p_min >= 1:
        return 1.0
    return float(-np.expm1(m * np.log1p(-p_min)))


def benjamini_hochberg(p_values, alpha: float):
    """BH step-up. Returns (reject mask, adjusted q-values); controls the false
    discovery rate at alpha for independent or positively dependent tests."""
    p = np.asarray(p_values, dtype=float).ravel()
    m = p.size
    if m == 0:
        return np.zeros(0, bool), np.zeros(0)
    order = np.argsort(p, kind="stable")
    q_sorted = p[order] * m / np.arange(1, m + 1)
    q_sorted = np.minimum.accumulate(q_sorted[::-1])[::-1]
    q = np.empty(m)
    q[order] = np.minimum(q_sorted, 1.0)
    shape = np.shape(p_values)
    return (q <= alpha).reshape(shape), q.reshape(shape)
