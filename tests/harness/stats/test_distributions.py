"""Distributions against tabulated values (sources cited) and an
arbitrary-precision oracle (mpmath, 50 digits) deep into the tails."""
import math

import mpmath as mp
import numpy as np
import pytest

from harness.stats import distributions as D

mp.mp.dps = 50

# Abramowitz & Stegun (1964), Table 26.1: P(x) = Phi(x), and 26.2.23 critical values
NORMAL_TABLE = [(0.0, 0.5), (0.5, 0.691462461274013), (1.0, 0.841344746068543), (1.96, 0.975002104851780),
                (2.0, 0.977249868051821), (3.0, 0.998650101968370), (4.0, 0.999968328758167)]
# Student t critical values t_{q, df} (A&S Table 26.10; also NIST/SEMATECH e-Handbook 1.3.6.7.2)
T_TABLE = [(0.975, 1, 12.7062047361747), (0.975, 10, 2.22813885198627), (0.975, 30, 2.04227245630124),
           (0.995, 5, 4.03214298355523), (0.95, 2, 2.91998558035372)]
# As printed to 3 decimals in the NIST e-Handbook table 1.3.6.7.2 (upper critical values of t)
T_TABLE_PRINTED = [(0.999, 20, 3.552), (0.99, 100, 2.364), (0.95, 60, 1.671)]
# df = 1 is the Cauchy distribution: t_q = tan(pi (q - 1/2)) exactly
T_CAUCHY = [0.6, 0.9, 0.999, 1 - 1e-12]
# Chi-square critical values chi2_{q, df} (A&S Table 26.8; NIST e-Handbook 1.3.6.7.4)
CHI2_TABLE = [(0.95, 1, 3.84145882069412), (0.95, 10, 18.3070380532751), (0.99, 2, 9.21034037197618),
              (0.05, 10, 3.94029913611906), (0.999, 5, 20.5150056524329), (0.01, 30, 14.9534565284493)]
# Kolmogorov-Smirnov critical values of D_n (Massey 1951, Table 1; 3 decimals as printed)
KS_TABLE = [(5, 0.05, 0.565), (10, 0.05, 0.409), (20, 0.05, 0.294), (10, 0.01, 0.490), (30, 0.05, 0.242)]


@pytest.mark.parametrize("x,p", NORMAL_TABLE)
def test_normal_table(x, p):
    assert D.norm_cdf(x) == pytest.approx(p, rel=1e-13)
    assert D.norm_sf(-x) == pytest.approx(p, rel=1e-13)
    if 0 < x:
        assert D.norm_ppf(p) == pytest.approx(x, rel=1e-11)


QUANTILE_TABLES = [("t", D.t_ppf, D.t_cdf, q, df, x) for q, df, x in T_TABLE] + \
                  [("chi2", D.chi2_ppf, D.chi2_cdf, q, df, x) for q, df, x in CHI2_TABLE]


@pytest.mark.parametrize("name,ppf,cdf,q,df,x", QUANTILE_TABLES,
                         ids=[f"{r[0]}-{r[3]}-{r[4]}" for r in QUANTILE_TABLES])
def test_quantile_tables(name, ppf, cdf, q, df, x):
    assert ppf(q, df) == pytest.approx(x, rel=1e-11)
    assert cdf(x, df) == pytest.approx(q, rel=1e-12)


@pytest.mark.parametrize("q,df,t", T_TABLE_PRINTED)
def test_t_table_printed_precision(q, df, t):
    assert round(D.t_ppf(q, df), 3) == t


@pytest.mark.parametrize("q", T_CAUCHY)
def test_t_one_dof_is_cauchy(q):
    assert D.t_ppf(q, 1) == pytest.approx(float(mp.tan(mp.pi * (mp.mpf(q) - mp.mpf(1) / 2))), rel=1e-9)


@pytest.mark.parametrize("n,alpha,d", KS_TABLE)
def test_ks_table(n, alpha, d):
    # the printed critical value rounds d_crit to 3 decimals: P(D_n >= d) brackets alpha
    assert D.ks_sf(d - 0.0015, n) > alpha * 0.93
    assert D.ks_sf(d + 0.0015, n) < alpha * 1.07


def test_ks_exact_small_cases():
    # n = 1: P(D_1 >= d) = 2 (1 - d) for d >= 1/2
    for d in (0.55, 0.7, 0.9):
        assert D.ks_sf(d, 1) == pytest.approx(2 * (1 - d), rel=1e-12)
    # limiting distribution: P(K > 1.3581) = 0.05 (Smirnov 1948 table)
    assert D.kolmogorov_sf(1.35810) == pytest.approx(0.05, rel=2e-4)


def _mp_t_sf(t, df):
    x = mp.mpf(df) / (df + mp.mpf(t) ** 2)
    half = mp.betainc(mp.mpf(df) / 2, mp.mpf(1) / 2, 0, x, regularized=True) / 2
    return half if t > 0 else 1 - half


@pytest.mark.parametrize("x", [-38.0, -20.0, -8.0, -1.5, 0.3, 5.0, 12.0, 37.5])
def test_normal_tails_against_mpmath(x):
    exact = float(mp.ncdf(x))
    assert D.norm_cdf(x) == pytest.approx(exact, rel=1e-13)
    assert D.norm_sf(-x) == pytest.approx(exact, rel=1e-13)


@pytest.mark.parametrize("p", [1e-300, 1e-100, 1e-20, 1e-8, 0.01, 0.4])
def test_normal_quantile_against_mpmath(p):
    # invert mpmath's ncdf by its own root finder
    exact = float(mp.findroot(lambda x: mp.log(mp.ncdf(x)) - mp.log(p), -math.sqrt(-2 * math.log(p)) + 0.1))
    assert D.norm_ppf(p) == pytest.approx(exact, rel=1e-12)
    assert D.norm_isf(p) == pytest.approx(-exact, rel=1e-12)


@pytest.mark.parametrize("df", [1, 2, 3, 7.5, 30, 1000])
@pytest.mark.parametrize("t", [-6.0, -0.4, 0.0, 1.2, 9.0, 300.0, 1e8])
def test_t_sf_against_mpmath(df, t):
    exact = float(_mp_t_sf(t, df))
    assert D.t_sf(t, df) == pytest.approx(exact, rel=1e-11)


@pytest.mark.parametrize("df", [1, 3, 10, 250])
@pytest.mark.parametrize("q", [1e-280, 1e-40, 1e-6, 0.02])
def test_t_isf_far_tail_against_mpmath(df, q):
    x = D.t_isf(q, df)
    assert float(_mp_t_sf(mp.mpf(x), df)) == pytest.approx(q, rel=1e-9)


@pytest.mark.parametrize("df", [1, 2, 5, 40, 400])
@pytest.mark.parametrize("x", [1e-3, 0.7, 3.0, 50.0, 900.0, 1300.0])
def test_chi2_against_mpmath(df, x):
    sf = float(mp.gammainc(mp.mpf(df) / 2, mp.mpf(x) / 2, mp.inf, regularized=True))
    cdf = float(mp.gammainc(mp.mpf(df) / 2, 0, mp.mpf(x) / 2, regularized=True))
    if sf > 1e-300:
        assert D.chi2_sf(x, df) == pytest.approx(sf, rel=1e-11)
    if cdf > 1e-300:
        assert D.chi2_cdf(x, df) == pytest.approx(cdf, rel=1e-11)


def test_p_values_do_not_underflow_where_representable():
    assert 0 < D.norm_sf(37.0) < 1e-290
    assert 0 < D.t_sf(1e100, 3) < 1e-290
    assert 0 < D.chi2_sf(1350.0, 2) < 1e-290


def test_arrays_and_f_distribution():
    x = np.linspace(-3, 3, 7)
    assert np.allclose(D.t_cdf(x, 5) + D.t_sf(x, 5), 1.0, rtol=1e-14)
    # F(d1, d2) sf against the incomplete-beta identity computed with mpmath
    exact = float(mp.betainc(5, 2.5, 0, 10 / (10 + 5 * 3.0), regularized=True))
    assert D.f_sf(3.0, 5, 10) == pytest.approx(exact, rel=1e-12)


def test_quantile_arguments_are_checked():
    with pytest.raises(ValueError, match="p in"):
        D.norm_ppf(1.5)
    with pytest.raises(ValueError, match="q in"):
        D.t_isf(-0.1, 3)


def test_harness_does_not_import_scipy():
    import subprocess
    import sys
    code = "import sys, harness, harness.stats, furnace.cli, estimators, analytic_scenes; print('scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_scalar_paths_are_the_array_paths_bit_for_bit():
    """norm_ppf / norm_isf / norm_cdf / norm_sf / t_sf take a plain-float path for one finite
    number (the verdict asks for thousands of scalars): the same operations in the same order, so
    each result equals the array path's exactly (for t_sf, a one-element array's, whose incomplete
    beta is the scalar continued fraction), and bad input is refused alike."""
    rng = np.random.default_rng(3)
    ps = np.r_[rng.random(400), 10.0 ** -rng.uniform(0, 300, 400), 1 - 10.0 ** -rng.uniform(1, 16, 100),
               0.0, 1.0, 0.02425, 1 - 0.02425, 0.5]
    for f in (D.norm_ppf, D.norm_isf):
        assert [f(float(p)) for p in ps] == list(f(ps))
    xs = np.r_[rng.normal(0, 5, 400), rng.normal(0, 1e120, 50), 0.0, 40.0, -40.0]
    for f in (D.norm_cdf, D.norm_sf):
        assert np.array_equal([f(float(x)) for x in xs], f(xs))
    for df in (1, 2, 3.5, 7, 23, 100, 1e6):     # (one element: the incomplete beta's scalar path, as before)
        assert all(D.t_sf(float(x), df) == D.t_sf(np.array([x]), np.array([float(df)]))[0] for x in xs)
    for bad in (-0.1, 1.1):
        with pytest.raises(ValueError):
            D.norm_ppf(bad)


# ---------------------------------------------------------------- Behrens-Fisher
def _bf_oracle(x, fa, fb, wa, wb):
    """P(wa Ta + wb Tb > x) by mpmath's adaptive quadrature at 30 digits, with breaks where the
    integrand turns (Tb near x / wb): an oracle independent of bf_sf's trapezoid in sinh."""
    with mp.workdps(30):
        def sf(t, f):
            t = mp.mpf(t)
            h = 0.5 * mp.betainc(mp.mpf(f) / 2, 0.5, 0, f / (f + t * t), regularized=True) if t != 0 else 0.5
            return h if t > 0 else 1 - h

        def pdf(v, f):
            f = mp.mpf(f)
            return mp.gamma((f + 1) / 2) / (mp.sqrt(f * mp.pi) * mp.gamma(f / 2)) * (1 + v * v / f) ** (-(f + 1) / 2)
        k = mp.mpf(x) / wb
        return float(mp.quad(lambda v: pdf(v, fb) * sf((x - wb * v) / wa, fa), [-mp.inf, 0, k - 2, k, k + 2, mp.inf]))


@pytest.mark.parametrize("x,fa,fb,wa,wb", [(2.0, 3, 7, 0.6, 0.8), (9.0, 3, 7, 0.6, 0.8), (40.0, 2, 5, 0.3, 0.95),
                                            (6.0, 23, 23, 0.9, 0.436), (25.0, 11, 4, 0.5, 0.866),
                                            (0.7, 1, 30, 0.8, 0.6), (400.0, 3, 3, 0.6, 0.8)])
def test_behrens_fisher_against_mpmath(x, fa, fb, wa, wb):
    """(400 on 3 dof: the split far-tail branch; the others the one integral.)"""
    assert D.bf_sf(x, fa, fb, wa, wb) == pytest.approx(_bf_oracle(x, fa, fb, wa, wb), rel=1e-12)
    assert D.bf_sf(x, fb, fa, wb, wa) == pytest.approx(D.bf_sf(x, fa, fb, wa, wb), rel=1e-13)   # (either order)
    assert D.bf_sf(-x, fa, fb, wa, wb) == pytest.approx(1 - D.bf_sf(x, fa, fb, wa, wb), rel=1e-13)


@pytest.mark.parametrize("x", [0.3, 2.0, 40.0, 150.0, 4000.0, 4e6])
def test_behrens_fisher_of_two_cauchy_variables_is_cauchy(x):
    """t on 1 dof is Cauchy, and wa Ta + wb Tb is Cauchy of scale wa + wb: P = atan2(wa + wb, x) / pi
    exactly, from the body to tails where the sum is split (bf_sf's far-tail branch)."""
    assert D.bf_sf(x, 1, 1, 0.6, 0.8) == pytest.approx(math.atan2(1.4, x) / math.pi, rel=1e-9)


def test_behrens_fisher_limits():
    """One weight zero: Student t; infinite dof: the normal of variance wa^2 + wb^2."""
    assert D.bf_sf(2.0, 10, 4, 1.0, 0.0) == pytest.approx(D.t_sf(2.0, 10), rel=1e-14)
    assert D.bf_sf(2.0, 10, 4, 0.0, 1.0) == pytest.approx(D.t_sf(2.0, 4), rel=1e-14)
    for x, wa, wb in ((2.0, 1.0, 1.0), (12.0, 1.0, 1.0), (5.0, 0.3, 4.0), (35.0, 0.3, 4.0)):
        h = math.hypot(wa, wb)
        assert D.bf_sf(x * h, math.inf, math.inf, wa, wb) == pytest.approx(float(D.norm_sf(x)), rel=1e-11)
    assert D.bf_sf(0.0, 3, 3, 0.6, 0.8) == 0.5


@pytest.mark.parametrize("q,fa,fb", [(0.025, 23, 23), (0.005, 11, 4), (1e-7, 3, 3), (1e-7, 1, 1), (0.9, 5, 8)])
def test_behrens_fisher_quantile_inverts(q, fa, fb):
    x = D.bf_isf(q, fa, fb, 0.6, 0.8)
    assert D.bf_sf(x, fa, fb, 0.6, 0.8) == pytest.approx(q, rel=1e-10)
    if fa == fb == 1:
        assert x == pytest.approx(1.4 / math.tan(math.pi * q), rel=1e-9)


def test_behrens_fisher_step_is_converged(monkeypatch):
    """Halving the trapezoid's widest step moves no value by more than 1e-12 relative."""
    cases = [(2.0, 3, 7, 0.6, 0.8), (9.0, 23, 5, 0.9, 0.436), (300.0, 2, 2, 0.6, 0.8)]
    before = [D.bf_sf(*c) for c in cases]
    monkeypatch.setattr(D, "_BF_STEP", D._BF_STEP / 2)
    assert [D.bf_sf(*c) for c in cases] == pytest.approx(before, rel=1e-12)


def test_behrens_fisher_arguments_are_checked():
    for bad in ((1.0, 0, 3, 0.5, 0.5), (1.0, 3, 3, -0.1, 0.5), (math.nan, 3, 3, 0.5, 0.5)):
        with pytest.raises(ValueError):
            D.bf_sf(*bad)


def test_a_t_quantile_of_nan_dof_is_nan_at_once():
    """(A comparison with one batch on a side once asked for one, and the root search's bracket,
    NaN, never closed.)"""
    assert math.isnan(D.t_isf(0.005, math.nan)) and math.isnan(D.t_ppf(0.995, math.nan))
