"""Arithmetic on row blocks (3, n): the kernel's dot products and linear forms."""
from __future__ import annotations

import numpy as np

__all__ = ["dot", "lin"]


def lin(x, a):
    """sum_i a[i] x[i] for rows x (3, n) and constants a (3,), skipping zero coefficients
    (axis-aligned planes need one product, not three)."""
    terms = [i for i in range(3) if a[i] != 0]
    if not terms:
        return np.zeros(x.shape[1], x.dtype)
    out = x[terms[0]] * a[terms[0]]
    for i in terms[1:]:
        out += x[i] * a[i]
    return out


def dot(a, b, out):
    """out = a . b for (3, n) row blocks (either may be one column (3, 1)); ``einsum`` is one
    pass, twice as fast as five ufunc calls."""
    if a.shape[1] == 1 and b.shape[1] == 1:
        out[...] = a[:, 0] @ b[:, 0]
        return out
    if a.shape[1] == 1:
        return np.matmul(a[:, 0], b, out=out)
    if b.shape[1] == 1:
        return np.matmul(b[:, 0], a, out=out)
    return np.einsum("ij,ij->j", a, b, out=out)
