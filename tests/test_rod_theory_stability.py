"""Linear stability of the clamped twisted rod under tension: closed form vs independent methods."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from rodcont.rod.stability import (
    characteristic_function,
    critical_moment,
    critical_moment_dimensionless,
    critical_moment_spectral,
    critical_turns,
    greenhill_clamped,
)


def test_greenhill_limit_f0():
    # Independent: first positive root of tan x = x beyond pi, by bisection on a different bracket.
    x = brentq(lambda x: np.tan(x) - x, np.pi + 1e-3, 1.5 * np.pi - 1e-3, xtol=1e-14)
    mu0 = critical_moment_dimensionless(0.0)
    assert abs(mu0 - 2 * x) < 1e-10
    assert abs(mu0 - greenhill_clamped()) < 1e-12
    # the classical "2 pi * 1.4303", a 4-decimal figure: its rounding (5e-5) is the tolerance
    assert abs(mu0 / (2 * np.pi) - 1.4303) < 5e-5  # measured 3.3e-6
    # continuity at F -> 0 (the raw determinant is identically zero at F = 0): the change at
    # F = 1e-10 is the slope times F, the slope from F = 1e-4 (0.1484); measured 4e-16 (a few
    # ulp of mu ~ 9)
    slope = (critical_moment_dimensionless(1e-4) - mu0) / 1e-4
    assert abs(critical_moment_dimensionless(1e-10) - mu0 - slope * 1e-10) < 1e-14


@pytest.mark.parametrize("F", [0.0, 0.5, 10.0, 100.0, 400.0, 1000.0])
def test_against_chebyshev_eigenproblem(F):
    mu = critical_moment_dimensionless(F)
    mu_cheb = critical_moment_spectral(F, N=64)
    # measured 4.9e-12 (F = 0), 1.4e-12 (0.5), <= 5.2e-14 relative (F >= 10): 5e-11
    assert abs(mu - mu_cheb) < 5e-11 * mu


def test_infinite_rod_limit():
    # M_c -> 2 sqrt(K0 f); the next term is pi^2 / sqrt(F) (the root tends to q = pi/2)
    prev = np.inf
    for F in [1e2, 1e3, 1e4, 1e6, 1e8]:
        mu = critical_moment_dimensionless(F)
        rel = mu / (2 * np.sqrt(F)) - 1
        assert 0 < rel < prev
        prev = rel
        if F >= 1e4:
            # the remainder of the two-term expansion is O(1/F): measured 5.1e-4, 3.8e-6,
            # 2.2e-8 at F = 1e4, 1e6, 1e8, i.e. <= 5.1 / F: tolerance 50 / F
            assert abs((mu - 2 * np.sqrt(F)) * np.sqrt(F) / np.pi**2 - 1) < 50 / F
    assert prev < 1e-7


def test_no_zero_below_two_sqrt_K0f_and_sign_at_start():
    # Phi < 0 on the whole scan before the first zero, for many F (robust bracketing)
    for F in np.geomspace(1e-6, 1e4, 25):
        mu = critical_moment_dimensionless(F)
        qc = 0.25 * np.sqrt(mu**2 - 4 * F)
        q = np.linspace(1e-4, qc * (1 - 1e-9), 2000)
        assert np.all(characteristic_function(q, F) < 0)


def _shooting_det_dim(M, f, K0, L):
    """det [w(L), w'(L)] of the two solutions of K0 w'''' - i M w''' - f w'' = 0 with
    w(0) = w'(0) = 0, in dimensional form (no use of F = f L^2 / K0), by solve_ivp."""

    def rhs(s, y):
        w, w1, w2, w3 = y
        return [w1, w2, w3, (1j * M * w3 + f * w2) / K0]

    cols = []
    for ic in ([0, 0, 1, 0], [0, 0, 0, 1]):
        sol = solve_ivp(
            rhs, (0, L), np.array(ic, dtype=complex), method="DOP853", rtol=1e-12, atol=1e-14
        )
        cols.append(sol.y[:2, -1])
    return np.linalg.det(np.array(cols).T)


def _shooting_det(mu, F):
    """The same with K0 = L = 1 (then M = mu, f = F)."""
    return _shooting_det_dim(mu, F, 1.0, 1.0)


@pytest.mark.parametrize("F", [0.0, 10.0, 100.0])
def test_shooting_determinant_vanishes(F):
    mu = critical_moment_dimensionless(F)
    d0 = abs(_shooting_det(mu, F))
    d_off = min(abs(_shooting_det(mu * (1 + 1e-3), F)), abs(_shooting_det(mu * (1 - 1e-3), F)))
    assert d0 < 1e-9 * d_off  # measured 9.6e-11, 6.7e-11, 1.7e-11 (ODE rtol 1e-12)


def _real_shooting_det(M, f, K0, L):
    """The shooting determinant times exp(-i M L / (2 K0)): real for real M (measured
    |Im| / |.| <= 6e-13 on the scans below), so its zeros can be bracketed."""
    return (_shooting_det_dim(M, f, K0, L) * np.exp(-0.5j * M * L / K0)).real


@pytest.mark.parametrize(
    "f, K0, L", [(2.5, 1.7, 3.0), (2.5 / 4, 1.7, 6.0), (10.0, 1.0, 1.0), (0.0, 1.7, 3.0)]
)
def test_dimensional_wrappers(f, K0, L):
    """critical_moment / critical_turns against the first zero of the dimensional shooting
    determinant (the ODE integrated in f, K0, L directly: a wrong F = f L^2 / K0 or K0 / L
    scaling moves the zero). (2.5/4, 1.7, 6) is (2.5, 1.7, 3) at the same F: M_c halves."""
    K3 = 1.3
    Mc = critical_moment(f, K0, L)
    g = lambda M: _real_shooting_det(M, f, K0, L)  # noqa: E731
    M0 = brentq(g, 0.99 * Mc, 1.01 * Mc, xtol=1e-15, rtol=1e-15)
    # measured |M0 / Mc - 1| <= 8.5e-14 on these four cases (ODE rtol 1e-12): 1e-12
    assert abs(M0 / Mc - 1) < 1e-12
    # and it is the first zero: no sign change on (0, M0) (measured: g > 0 on the whole scan)
    assert np.all(np.array([g(M) for M in np.linspace(0.02, 0.98, 16) * M0]) > 0)
    # straight rod: tau = 2 pi n / L, M = K3 tau (the rod model's own BP is checked against
    # critical_turns in test_rod_scenes and test_rod_buckled, and an independent linearised
    # rod in the turns directly, four (f, K0, K3, L), in test_rod_anisotropic)
    assert abs(K3 * 2 * np.pi * critical_turns(f, K0, K3, L) / L / M0 - 1) < 1e-12
    if f == 0.0:
        # Greenhill limit of the clamped rod: M L / K0 = 2 x1 with tan x1 = x1 (x1 = 4.4934),
        # i.e. 8.98682 = 2.8606 pi; measured difference 0 (same root, found independently)
        x1 = brentq(lambda x: np.tan(x) - x, np.pi + 1e-3, 1.5 * np.pi - 1e-3, xtol=1e-14)
        assert abs(Mc * L / K0 - 2 * x1) < 1e-12
        assert abs(Mc * L / K0 - 8.986818916) < 1e-9  # a 10-digit figure; measured 1.8e-10


def test_negative_tension_rejected():
    with pytest.raises(ValueError):
        characteristic_function(1.0, -1.0)
