"""Distributions written here (no SciPy): normal, Student t, chi-square, F,
the Behrens-Fisher distribution (a weighted sum of two Student t variables), and the
Kolmogorov-Smirnov one-sample test.

Accuracy: ~1e-14 relative in the body; tails computed directly (sf never as
1 - cdf), so p-values down to ~1e-300 keep their relative accuracy.
Methods: erfc from the C library (math.erfc); regularised incomplete beta by
its continued fraction (modified Lentz, Numerical Recipes 3rd ed. 6.4);
regularised incomplete gamma by series / continued fraction (ibid. 6.2);
normal quantile by Acklam's rational approximation refined by Halley steps;
other quantiles by safeguarded Newton iteration on the cdf or sf.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["norm_cdf", "norm_sf", "norm_ppf", "norm_isf", "t_cdf", "t_sf", "t_ppf", "t_isf",
           "chi2_cdf", "chi2_sf", "chi2_ppf", "chi2_isf", "f_sf", "bf_sf", "bf_isf", "betainc", "gammainc",
           "ks_statistic", "ks_sf", "kolmogorov_sf", "ks_test"]

_erfc_u = np.frompyfunc(math.erfc, 1, 1)
_lgamma_u = np.frompyfunc(math.lgamma, 1, 1)


def _erfc(x):
    return np.asarray(_erfc_u(np.asarray(x, float)), dtype=float)


def _lgamma(x):
    return np.asarray(_lgamma_u(np.asarray(x, float)), dtype=float)
_SQRT2 = math.sqrt(2.0)


def _f(x):
    return np.asarray(x, dtype=np.float64)


def _out(v, like):
    v = np.asarray(v, dtype=np.float64)
    return float(v) if np.ndim(like) == 0 else v


# ---------------------------------------------------------------- normal
def norm_cdf(x):
    if _scalar(x):
        return 0.5 * math.erfc(-float(x) / _SQRT2)
    x = _f(x)
    return _out(0.5 * _erfc(-x / _SQRT2).astype(float), x)


def norm_sf(x):
    if _scalar(x):
        return 0.5 * math.erfc(float(x) / _SQRT2)
    x = _f(x)
    return _out(0.5 * _erfc(x / _SQRT2).astype(float), x)


_A = (-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02, 1.383577518672690e+02,
      -3.066479806614716e+01, 2.506628277459239e+00)
_B = (-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02, 6.680131188771972e+01,
      -1.328068155288572e+01)
_C = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00, -2.549732539343734e+00,
      4.374664141464968e+00, 2.938163982698783e+00)
_D = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00)


def _acklam(p):
    p = _f(p)
    x = np.empty_like(p)
    lo, hi = p < 0.02425, p > 1 - 0.02425
    mid = ~(lo | hi)
    q = p[mid] - 0.5
    r = q * q
    x[mid] = (((((_A[0] * r + _A[1]) * r + _A[2]) * r + _A[3]) * r + _A[4]) * r + _A[5]) * q / \
             (((((_B[0] * r + _B[1]) * r + _B[2]) * r + _B[3]) * r + _B[4]) * r + 1)
    for sel, sign, pp in ((lo, 1.0, p[lo]), (hi, -1.0, 1 - p[hi])):
        q = np.sqrt(-2 * np.log(pp))
        x[sel] = sign * (((((_C[0] * q + _C[1]) * q + _C[2]) * q + _C[3]) * q + _C[4]) * q + _C[5]) / \
            ((((_D[0] * q + _D[1]) * q + _D[2]) * q + _D[3]) * q + 1)
    return x


_SCALARS = (float, int, np.float64)


def _scalar(*xs) -> bool:
    """Whether every argument is one finite number: the plain-float paths, which do the array
    paths' operations in the same order (np.exp and np.log on floats, so that each result is bit
    for bit the array path's) without NumPy's per-call overhead on masks and temporaries
    (a scalar quantile cost 0.23 ms; the verdict asks for thousands)."""
    return all(type(x) in _SCALARS and math.isfinite(x) for x in xs)


def _acklam_scalar(p: float) -> float:
    if 0.02425 <= p <= 1 - 0.02425:
        q = p - 0.5
        r = q * q
        return (((((_A[0] * r + _A[1]) * r + _A[2]) * r + _A[3]) * r + _A[4]) * r + _A[5]) * q / \
            (((((_B[0] * r + _B[1]) * r + _B[2]) * r + _B[3]) * r + _B[4]) * r + 1)
    sign, pp = (1.0, p) if p < 0.02425 else (-1.0, 1 - p)
    q = float(np.sqrt(-2 * np.log(pp)))
    return sign * (((((_C[0] * q + _C[1]) * q + _C[2]) * q + _C[3]) * q + _C[4]) * q + _C[5]) / \
        ((((_D[0] * q + _D[1]) * q + _D[2]) * q + _D[3]) * q + 1)


def _norm_ppf_scalar(p: float) -> float:
    if not 0 <= p <= 1:
        raise ValueError(f"norm_ppf needs p in [0, 1], got {p!r}")
    if p == 0 or p == 1:
        return -math.inf if p == 0 else math.inf
    x = _acklam_scalar(p)
    for _ in range(3):
        e = 0.5 * math.erfc(-x / _SQRT2) - p if x < 0 else -(0.5 * math.erfc(x / _SQRT2) - (1 - p))
        u = e * math.sqrt(2 * math.pi) * float(np.exp(x * x / 2))
        x = x - u / (1 + x * u / 2)
    return x


def norm_ppf(p):
    """Quantile of the standard normal; p in (0, 1), 0 -> -inf, 1 -> inf."""
    if _scalar(p):
        return _norm_ppf_scalar(float(p))
    p = _f(p)
    pa = np.atleast_1d(p)
    if np.any((pa < 0) | (pa > 1) | np.isnan(pa)):
        raise ValueError(f"norm_ppf needs p in [0, 1], got {p!r}")
    inner = (pa > 0) & (pa < 1)
    x = np.where(pa == 0, -np.inf, np.inf).astype(float)
    if inner.any():
        pi = pa[inner]
        xi = _acklam(pi)
        # Halley refinement against the tail that is small (relative accuracy)
        for _ in range(3):
            lower = xi < 0
            e = np.where(lower, norm_cdf(xi) - pi, -(norm_sf(xi) - (1 - pi)))
            # for the upper tail use sf and 1 - p computed as is (p near 1 is already rounded)
            u = e * math.sqrt(2 * math.pi) * np.exp(xi * xi / 2)
            xi = xi - u / (1 + xi * u / 2)
        x[inner] = xi
    return _out(x.reshape(np.shape(p)), p)


def norm_isf(q):
    """Inverse survival function: x with P(Z > x) = q, accurate for tiny q."""
    if _scalar(q):
        return -_norm_ppf_scalar(float(q))
    q = _f(q)
    return _out(-np.asarray(norm_ppf(q)), q)


# ------------------------------------------------------------ incomplete beta
_TINY = 1e-300


def _lentz_step(an, bn, c, d):
    """One step of the modified Lentz algorithm for a continued fraction
    b0 + a1/(b1 + a2/(b2 + ...)): returns the new (c, d) and the factor that
    multiplies the running value."""
    d = bn + an * d
    d = np.where(np.abs(d) < _TINY, _TINY, d)
    c = bn + an / c
    c = np.where(np.abs(c) < _TINY, _TINY, c)
    d = 1.0 / d
    return c, d, d * c


def _betacf(a, b, x, itmax=500, eps=1e-16):
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = np.ones_like(x)
    d = 1.0 - qab * x / qap
    d = np.where(np.abs(d) < _TINY, _TINY, d)
    d = 1.0 / d
    h = d.copy()
    active = np.ones(x.shape, bool)
    for m in range(1, itmax + 1):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        c, d, _ = _lentz_step(aa, 1.0, c, d)
        h = np.where(active, h * d * c, h)
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        c, d, de = _lentz_step(aa, 1.0, c, d)
        h = np.where(active, h * de, h)
        active &= np.abs(de - 1.0) > eps
        if not active.any():
            break
    return h


def _betacf_scalar(a, b, x, itmax=500, eps=1e-16):
    """:func:`_betacf` for one point, in plain floats (the same continued fraction and steps; a
    scalar call of the array version spends its time in NumPy's per-call overhead)."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    d = 1.0 / (_TINY if abs(d) < _TINY else d)
    h = d
    for m in range(1, itmax + 1):
        m2 = 2 * m
        for aa in (m * (b - m) * x / ((qam + m2) * (a + m2)), -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))):
            d = 1.0 + aa * d
            d = 1.0 / (_TINY if abs(d) < _TINY else d)
            c = 1.0 + aa / c
            c = _TINY if abs(c) < _TINY else c
            de = d * c
            h *= de
        if abs(de - 1.0) <= eps:
            break
    return h


def _betainc_scalar(a: float, b: float, x: float) -> tuple[float, float]:
    if x <= 0:
        return 0.0, 1.0
    if x >= 1:
        return 1.0, 0.0
    logfront = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x > (a + 1) / (a + b + 2):
        val = math.exp(logfront) * _betacf_scalar(b, a, 1 - x) / b
        return 1 - val, val
    val = math.exp(logfront) * _betacf_scalar(a, b, x) / a
    return val, 1 - val


def betainc(a, b, x):
    """Regularised incomplete beta: returns (I_x(a, b), 1 - I_x(a, b)), each
    computed on the side where it is accurate."""
    a, b, x = np.broadcast_arrays(_f(a), _f(b), _f(x))
    if x.size == 1 and np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(np.isfinite(x)):
        i, j = _betainc_scalar(float(a.flat[0]), float(b.flat[0]), float(x.flat[0]))
        return np.full(x.shape, i), np.full(x.shape, j)
    a, b, x = a.astype(float).copy(), b.astype(float).copy(), x.astype(float).copy()
    i = np.zeros(x.shape)
    j = np.ones(x.shape)
    mid = (x > 0) & (x < 1)
    i[x >= 1], j[x >= 1] = 1.0, 0.0
    if mid.any():
        am, bm, xm = a[mid], b[mid], x[mid]
        lb = (_lgamma(am + bm) - _lgamma(am) - _lgamma(bm)).astype(float)
        logfront = lb + am * np.log(xm) + bm * np.log1p(-xm)
        swap = xm > (am + 1) / (am + bm + 2)
        aa, bb, xx = np.where(swap, bm, am), np.where(swap, am, bm), np.where(swap, 1 - xm, xm)
        val = np.exp(logfront) * _betacf(aa, bb, xx) / aa
        i[mid] = np.where(swap, 1 - val, val)
        j[mid] = np.where(swap, val, 1 - val)
    return i, j


# ----------------------------------------------------------- incomplete gamma
def gammainc(a, x, itmax=1000, eps=1e-16):
    """Regularised incomplete gamma: returns (P(a, x), Q(a, x))."""
    a, x = np.broadcast_arrays(_f(a), _f(x))
    a, x = a.astype(float).copy(), x.astype(float).copy()
    p = np.zeros(x.shape)
    q = np.ones(x.shape)
    pos = x > 0
    if not pos.any():
        return p, q
    lg = np.zeros(x.shape)
    lg[pos] = _lgamma(a[pos]).astype(float)
    ser = pos & (x < a + 1)
    if ser.any():
        aa, xx = a[ser], x[ser]
        ap = aa.copy()
        s = 1.0 / aa
        dl = s.copy()
        for _ in range(itmax):
            ap += 1
            dl *= xx / ap
            s += dl
            if np.all(np.abs(dl) < np.abs(s) * eps):
                break
        v = s * np.exp(-xx + aa * np.log(xx) - lg[ser])
        p[ser], q[ser] = v, 1 - v
    cf = pos & ~ser
    if cf.any():
        aa, xx = a[cf], x[cf]
        b = xx + 1 - aa
        c = np.full(xx.shape, 1 / _TINY)
        d = 1 / b
        h = d.copy()
        active = np.ones(xx.shape, bool)
        for i in range(1, itmax):
            an = -i * (i - aa)
            b = b + 2
            c, d, de = _lentz_step(an, b, c, d)
            h = np.where(active, h * de, h)
            active &= np.abs(de - 1) > eps
            if not active.any():
                break
        v = np.exp(-xx + aa * np.log(xx) - lg[cf]) * h
        q[cf], p[cf] = v, 1 - v
    return p, q


# ---------------------------------------------------------------- Student t
def _t_sf_scalar(t: float, df: float) -> float:
    if df == 1:
        cauchy = float(np.arctan2(1.0, abs(t))) / math.pi
        return cauchy if t > 0 else 1 - cauchy
    if abs(t) > 1e100:
        r = math.sqrt(df) / abs(t)
        x = r * r / (1 + r * r)
    else:
        x = df / (df + t * t)
    i, j = _betainc_scalar(df / 2, 0.5, x)
    return 0.5 * i if t > 0 else 0.5 + 0.5 * j


def t_sf(t, df):
    """P(T > t) for Student's t with df degrees of freedom (df may be non-integer)."""
    if _scalar(t, df) and df > 0:
        return _t_sf_scalar(float(t), float(df))
    t, df = np.broadcast_arrays(_f(t), _f(df))
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        r = np.sqrt(df) / np.abs(t)          # x = df / (df + t^2) without overflowing t^2
        x = np.where(np.abs(t) > 1e100, r * r / (1 + r * r), df / (df + t * t))
    i, j = betainc(df / 2, np.full(x.shape, 0.5), x)
    half = 0.5 * i            # P(|T| > |t|) / 2
    out = np.where(t > 0, half, 1 - half)
    # for t <= 0 compute 1 - half accurately: = 0.5 + 0.5 * (1 - I) = 0.5 + 0.5 j
    out = np.where(t > 0, half, 0.5 + 0.5 * j)
    cauchy = np.arctan2(1.0, np.abs(t)) / math.pi      # df = 1 in closed form (no overflow)
    out = np.where(df == 1, np.where(t > 0, cauchy, 1 - cauchy), out)
    out = np.where(np.isinf(t), np.where(t > 0, 0.0, 1.0), out)
    return _out(out, t if np.ndim(t) else t.reshape(()))


def t_cdf(t, df):
    t = _f(t)
    return _out(np.asarray(t_sf(-t, df)), t)


def _solve_positive(g, target, *, increasing: bool, x0: float = 1.0):
    """Root x > 0 of g(x) = target for a monotone g. Works on u = log x with
    h(u) = log g - log target (so tiny tail probabilities keep their relative
    accuracy): brackets the root by doubling steps from x0, then the Illinois
    variant of regula falsi, which keeps the bracket and converges
    superlinearly, to ~1e-15 relative."""
    lt = math.log(target)
    if not x0 > 0:                    # (NaN: a bracket of NaN never closes)
        return math.nan

    def h(u):
        v = g(math.exp(u))
        lv = math.log(v) if v > 0 else -1e308
        return (lv - lt) if increasing else (lt - lv)   # increasing in u

    u0 = math.log(x0)
    lo, hi = u0 - 0.5, u0 + 0.5
    flo, fhi = h(lo), h(hi)
    step = 1.0
    while flo > 0:
        lo -= step
        step *= 2
        if lo < -1500:
            return 0.0
        flo = h(lo)
    step = 1.0
    while fhi < 0:
        hi += step
        step *= 2
        if hi > 1500:
            return math.inf
        fhi = h(hi)
    side = 0
    for _ in range(200):
        if hi - lo <= 1e-15 * max(1.0, abs(lo)):
            break
        u = (lo * fhi - hi * flo) / (fhi - flo) if fhi != flo else 0.5 * (lo + hi)
        if not (lo < u < hi):
            u = 0.5 * (lo + hi)
        fu = h(u)
        if fu == 0:
            return math.exp(u)
        if fu < 0:
            lo, flo = u, fu
            if side == -1:
                fhi /= 2
            side = -1
        else:
            hi, fhi = u, fu
            if side == 1:
                flo /= 2
            side = 1
    return math.exp(0.5 * (lo + hi))


def _t_pdf(x, df):
    return math.exp(math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
                    - (df + 1) / 2 * math.log1p(x * x / df))


def _isf_end(q: float, name: str) -> float:
    """An upper quantile at an end of [0, 1] (q = 0: inf; q = 1: -inf) of a distribution on the
    whole line; any other q outside (0, 1) is refused."""
    if q == 0:
        return math.inf
    if q == 1:
        return -math.inf
    raise ValueError(f"{name} needs q in [0, 1], got {q!r}")


def t_isf(q, df):
    """x with P(T > x) = q."""
    q, df = float(q), float(df)
    if not (0 < q < 1):
        return _isf_end(q, "t_isf")
    if math.isnan(df):   # (no distribution: the root search would never bracket)
        return math.nan
    if q > 0.5:
        return -t_isf(1 - q, df)
    if q == 0.5:
        return 0.0
    if df == 1:          # Cauchy: sf(t) = atan2(1, t) / pi
        return 1.0 / math.tan(math.pi * q)
    if df == 2:          # sf(t) = (1 - t / sqrt(2 + t^2)) / 2
        return (1 - 2 * q) * math.sqrt(2.0 / (4 * q * (1 - q)))
    z = float(norm_isf(q))
    x0 = max(z + (z**3 + z) / (4 * df), 1e-3)   # Cornish-Fisher start
    return _solve_positive(lambda x: float(t_sf(x, df)), q, increasing=False, x0=x0)


def t_ppf(p, df):
    return -t_isf(p, df)


# ---------------------------------------------------------------- chi-square
def chi2_cdf(x, df):
    x = _f(x)
    p, _ = gammainc(_f(df) / 2, np.maximum(x, 0) / 2)
    return _out(p, x)


def chi2_sf(x, df):
    x = _f(x)
    _, q = gammainc(_f(df) / 2, np.maximum(x, 0) / 2)
    return _out(q, x)


def _chi2_pdf(x, df):
    if x <= 0:
        return 0.0
    k = df / 2
    return math.exp((k - 1) * math.log(x) - x / 2 - k * math.log(2) - math.lgamma(k))


def chi2_isf(q, df):
    q, df = float(q), float(df)
    if q == 0:
        return math.inf
    if q == 1:
        return 0.0
    if not (0 < q < 1):
        raise ValueError(f"chi2_isf needs q in [0, 1], got {q!r}")
    z = float(norm_isf(q))
    hh = 2.0 / (9 * df)
    x0 = df * max(1 - hh + z * math.sqrt(hh), 0.1) ** 3          # Wilson-Hilferty start
    return _solve_positive(lambda x: float(chi2_sf(x, df)), q, increasing=False, x0=x0)


def chi2_ppf(p, df):
    p, df = float(p), float(df)
    if p == 0:
        return 0.0
    if p > 0.5:
        return chi2_isf(1 - p, df)
    return _solve_positive(lambda x: float(chi2_cdf(x, df)), p, increasing=True)


def f_sf(x, d1, d2):
    """P(F > x) for the F distribution."""
    x = _f(x)
    i, j = betainc(_f(d2) / 2, _f(d1) / 2, _f(d2) / (_f(d2) + _f(d1) * np.maximum(x, 0)))
    return _out(np.where(x <= 0, 1.0, i), x)


# ------------------------------------------------------- Behrens-Fisher
_BF_STEP = 0.05
"""The trapezoid's widest step in s, where a t variable is sinh(s): the integrand is analytic in
s and decays exponentially at both ends, so the rule converges geometrically (at this step the
sums agree with steps of 0.02 to ~1e-12 relative; tests/harness/stats/test_distributions.py)."""
_BF_NODES = 40000
"""Beyond this many nodes (a far tail of a t variable on few dof) the sum is split (bf_sf)."""


def _t_sf_any(t, df: float):
    return norm_sf(t) if df == math.inf else t_sf(t, df)


def _t_pdf_rows(t, df: float):
    if df == math.inf:
        return np.exp(-0.5 * t * t) / math.sqrt(2 * math.pi)
    c = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    return np.exp(c - (df + 1) / 2 * np.log1p(t * t / df))


def _reach(df: float) -> float:
    """The s beyond which a t density on df dof, times cosh(s), is below ~1e-17 of its peak."""
    return 40.0 / min(df, 40.0) + 6.0


def _bf_sum(x: float, fa: float, wa: float, fb: float, wb: float, top: float, h: float) -> float:
    """The trapezoid in s (Tb = sinh(s)) of f(Tb) P(wa Ta > x - wb Tb) from -reach up to s = top
    (the last node weighted 1/2 where top ends the range inside it)."""
    lo = -_reach(fb)
    s = top - h * np.arange(int((top - lo) / h) + 1)
    t = np.sinh(s)
    w = _t_pdf_rows(t, fb) * np.cosh(s)
    w[0] *= 0.5
    return float(h * np.sum(w * np.asarray(_t_sf_any((x - wb * t) / wa, fa))))


def bf_sf(x: float, fa: float, fb: float, wa: float, wb: float) -> float:
    """P(wa Ta + wb Tb > x) for independent Student t variables Ta, Tb on fa, fb dof (math.inf:
    normal) and weights wa, wb >= 0: the Behrens-Fisher distribution. It is that of the
    difference of two normal means over the root of the sum of their estimated variances when
    the weights are s_a / sqrt(N_a), s_b / sqrt(N_b) over that root and each mean is independent
    of its own spread.

    One integral over the variable of the smaller weight, B = wb Tb (wb <= wa):
    E[P(wa Ta > x - B)], a trapezoid in s where Tb = sinh(s), its step fine enough to resolve
    the step of P(wa Ta > x - B) near B = x (width ~ wa). In a far tail of few dof, where that
    would take more than ``_BF_NODES`` nodes, it is split at c = x / 2:
    int_{v < c} f_B(v) S_A(x - v) dv + int_{u < c} f_A(u) S_B(x - u) du + S_A(c) S_B(c), each
    integrand smooth on its range and its cut-off end deep in both tails. Negative x by
    symmetry."""
    x, fa, fb, wa, wb = float(x), float(fa), float(fb), float(wa), float(wb)
    if not (fa > 0 and fb > 0 and wa >= 0 and wb >= 0) or math.isnan(x):
        raise ValueError(f"bf_sf needs dof > 0 and weights >= 0, got fa={fa!r}, fb={fb!r}, wa={wa!r}, wb={wb!r}")
    if wb > wa:
        fa, fb, wa, wb = fb, fa, wb, wa
    if wa == 0:
        return 1.0 if x < 0 else 0.0
    if wb == 0:
        return float(_t_sf_any(x / wa, fa))
    if x == 0:
        return 0.5
    if x < 0:
        return 1.0 - bf_sf(-x, fa, fb, wa, wb)
    if math.isinf(x):
        return 0.0
    h = min(_BF_STEP, 0.25 * wa / (wa + x))
    if (_reach(fb) * 2 + 1) / h <= _BF_NODES:
        return min(1.0, _bf_sum(x, fa, wa, fb, wb, _reach(fb), h))
    c = 0.5 * x
    tails = float(_t_sf_any(c / wa, fa)) * float(_t_sf_any(c / wb, fb))
    return min(1.0, _bf_sum(x, fa, wa, fb, wb, math.asinh(c / wb), _BF_STEP)
               + _bf_sum(x, fb, wb, fa, wa, math.asinh(c / wa), _BF_STEP) + tails)


def bf_isf(q: float, fa: float, fb: float, wa: float, wb: float) -> float:
    """x with bf_sf(x, fa, fb, wa, wb) = q."""
    q = float(q)
    if not (0 < q < 1):
        return _isf_end(q, "bf_isf")
    if q > 0.5:
        return -bf_isf(1 - q, fa, fb, wa, wb)
    if q == 0.5 or (wa == 0 and wb == 0):
        return 0.0
    x0 = float(norm_isf(q)) * math.hypot(wa, wb)
    return _solve_positive(lambda x: bf_sf(x, fa, fb, wa, wb), q, increasing=False, x0=max(x0, 1e-12))


# ------------------------------------------------------- Kolmogorov-Smirnov
def ks_statistic(u) -> float:
    """D_n = sup |F_n - F| for samples already mapped through their null cdf (uniform)."""
    u = np.sort(np.asarray(u, dtype=float).ravel())
    n = len(u)
    if n == 0:
        raise ValueError("ks_statistic needs at least one sample")
    i = np.arange(1, n + 1)
    return float(max(np.max(i / n - u), np.max(u - (i - 1) / n)))


def kolmogorov_sf(lam: float) -> float:
    """P(K > lam) for the limiting Kolmogorov distribution: 2 sum (-1)^(k-1) exp(-2 k^2 lam^2)."""
    if lam <= 0:
        return 1.0
    if lam < 0.2:
        return 1.0
    s = 0.0
    for k in range(1, 101):
        term = math.exp(-2 * k * k * lam * lam)
        s += term if k % 2 else -term
        if term < 1e-300:
            break
    return min(1.0, max(0.0, 2 * s))


def _ks_cdf_exact(n: int, d: float) -> float:
    """P(D_n < d), Marsaglia, Tsang & Wang (2003), "Evaluating Kolmogorov's distribution"."""
    k = int(n * d) + 1
    m = 2 * k - 1
    h = k - n * d
    H = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            if i - j + 1 >= 0:
                H[i, j] = 1.0
    for i in range(m):
        H[i, 0] -= h ** (i + 1)
        H[m - 1, i] -= h ** (m - i)
    if 2 * h - 1 > 0:
        H[m - 1, 0] += (2 * h - 1) ** m
    for i in range(m):
        for j in range(m):
            if i - j + 1 > 0:
                H[i, j] *= math.exp(-math.lgamma(i - j + 2))
    # H^n by repeated squaring, each factor carrying a power-of-ten exponent
    def mul(A, ea, B, eb):
        C = A @ B
        mx = np.max(np.abs(C))
        ec = ea + eb
        if mx > 1e100:
            C = C / 1e100
            ec += 100
        return C, ec

    Q, eq = np.eye(m), 0
    P, ep = H, 0
    nn = n
    while nn:
        if nn & 1:
            Q, eq = mul(Q, eq, P, ep)
        nn >>= 1
        if nn:
            P, ep = mul(P, ep, P, ep)
    s = Q[k - 1, k - 1]
    e = eq
    for i in range(1, n + 1):
        s = s * i / n
        if s < 1e-100:
            s *= 1e100
            e -= 100
    return s * 10.0**e


def ks_sf(d: float, n: int) -> float:
    """P(D_n >= d): exact (Marsaglia-Tsang-Wang) while the matrix is small
    (n d <= 100), otherwise, where p is tiny anyway, the limiting distribution
    with Stephens' (1970) correction lam = (sqrt n + 0.12 + 0.11 / sqrt n) d."""
    if d <= 0:
        return 1.0
    if d >= 1:
        return 0.0
    if n * d <= 100:
        return float(min(1.0, max(0.0, 1.0 - _ks_cdf_exact(n, d))))
    s = math.sqrt(n)
    return kolmogorov_sf((s + 0.12 + 0.11 / s) * d)


def ks_test(u) -> tuple[float, float]:
    """(D_n, p-value) of uniform samples u against U(0, 1)."""
    u = np.asarray(u, float).ravel()
    d = ks_statistic(u)
    return d, ks_sf(d, len(u))
