"""Localized helix: closed forms vs integration of the Kirchhoff (heavy-top) equations."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rodcont.rod.localized import (
    apex_angle,
    end_shortening,
    localized_cos_theta,
    localized_position,
    localized_response,
    localized_tangent,
    localized_writhe,
)
from rodcont.rod.stability import critical_moment_dimensionless

EZ = np.array([0.0, 0.0, 1.0])


def _kirchhoff_from_apex(m, X, t_eval=None):
    """Integrate K0 t' = M x t, M' = F x t, R' = t (K0 = f = 1, F = e_z) from the apex.

    The extra states accumulate int (1 - t_z) and Fuller's density (e_z x t).t'/(1 + t_z).
    The apex data use only the two first integrals (M.e_z = M.t = m, H = 1): at the apex
    theta' = 0, so H gives cos(theta_max) = m^2/2 - 1 and M.e_z gives phi'.
    """
    c = m * m / 2 - 1
    sn = np.sqrt(1 - c * c)
    t0 = np.array([sn, 0.0, c])
    dt0 = np.array([0.0, sn * m / (1 + c), 0.0])
    M0 = np.cross(t0, dt0) + m * t0

    def rhs(x, y):
        t, M = y[:3], y[3:6]
        dt = np.cross(M, t)
        fuller = np.cross(EZ, t) @ dt / (1 + t[2])
        return np.concatenate([dt, np.cross(EZ, t), t, [1 - t[2], fuller]])

    y0 = np.concatenate([t0, M0, np.zeros(5)])
    out = []
    for end in (X, -X):
        te = None
        if t_eval is not None:
            te = np.sort(t_eval[t_eval * end >= 0])[:: int(np.sign(end))]
        out.append(solve_ivp(rhs, (0, end), y0, method="DOP853", rtol=1e-13, atol=1e-15, t_eval=te))
    return out


@pytest.mark.parametrize("m", [0.3, 1.0, 1.5, 1.9])
def test_end_shortening_and_writhe_against_integration(m):
    b = np.sqrt(1 - m * m / 4)
    fwd, bwd = _kirchhoff_from_apex(m, 14 / b)  # tails e^{-28}; saddle growth ~1e-14 e^{14}
    dz = fwd.y[9, -1] - bwd.y[9, -1]
    wr = (fwd.y[10, -1] - bwd.y[10, -1]) / (2 * np.pi)
    # ODE rtol 1e-13: measured <= 5.5e-12 (dz ~ 4) and 4.2e-13 (Wr) over the four m
    assert abs(dz - end_shortening(m)) < 6e-11
    assert abs(wr - localized_writhe(m)) < 5e-12
    # both halves contribute equally (reversibility): measured 0
    assert abs(fwd.y[9, -1] + bwd.y[9, -1]) < 1e-13


@pytest.mark.parametrize("m", [0.5, 1.2])
def test_closed_form_shape_and_invariants(m):
    b = np.sqrt(1 - m * m / 4)
    X = 10 / b
    x = np.linspace(-X, X, 201)
    fwd, bwd = _kirchhoff_from_apex(m, X, t_eval=x)
    for sol in (fwd, bwd):
        xs = sol.t
        t_num = sol.y[:3].T
        # ODE rtol 1e-13 over |x| <= 10/b: measured t 2.3e-11, cos theta 5.2e-14, R 1.9e-11,
        # M.t 1.3e-13, M.e_z 2.2e-16, H 2.3e-13
        assert np.max(np.abs(t_num - localized_tangent(xs, m))) < 2e-10
        assert np.max(np.abs(t_num[:, 2] - localized_cos_theta(xs, m))) < 5e-13
        R0 = localized_position(np.array([0.0]), m)[0]
        assert np.max(np.abs(sol.y[6:9].T + R0 - localized_position(xs, m))) < 2e-10
        M = sol.y[3:6].T
        dt = np.cross(M, t_num)
        assert np.max(np.abs(np.sum(M * t_num, axis=1) - m)) < 1e-12  # M.t
        assert np.max(np.abs(M[:, 2] - m)) < 3e-15  # M.e_z
        assert np.max(np.abs(0.5 * np.sum(dt * dt, axis=1) + t_num[:, 2] - 1)) < 2e-12  # H
    # the tails lie on the z axis (closed form distance from the axis 2 b sech(b x))
    R = localized_position(x, m)
    # values <= 1.94: measured <= 1.6e-15 (the old default rtol 1e-5 allowed 2e-5)
    np.testing.assert_allclose(
        np.hypot(R[:, 0], R[:, 1]), 2 * b / np.cosh(b * x), rtol=0, atol=2e-14
    )


def test_limits_and_domain():
    # the limits with their leading terms: Wr = 1 - m/pi + O(m^3) at m -> 0 (measured 3.2e-10
    # from 1 at m = 1e-9), Wr = (2/pi) sqrt(2 - m) + ... at m -> 2 (6.4e-7 at 2 - 1e-12)
    assert abs(localized_writhe(1e-9) - 1) < 1e-9
    assert abs(localized_writhe(2 - 1e-12)) < 1e-6
    assert abs(end_shortening(1e-9) - 4) < 1e-15  # planar elastica loop (measured 0)
    assert abs(np.cos(apex_angle(1.0)) + 0.5) < 2e-15  # measured 2.2e-16
    for bad in (0.0, 2.0, -0.5):
        with pytest.raises(ValueError):
            localized_writhe(bad)


def test_response_curve_meets_straight_branch_buckling_for_long_rods():
    # m -> 2 is the infinite rod's buckling moment; the clamped rod buckles at
    # M_c L/K0 = 2 sqrt(F) + pi^2 / sqrt(F) + ..., so n_c / n(m -> 2) - 1 = O(1/F)
    k3 = 1.4
    for F in (1e3, 1e4, 1e5):
        n_inf, z_inf = localized_response(2 - 1e-13, F, k3)
        n_c = critical_moment_dimensionless(F) / (2 * np.pi * k3)
        # z(m) - 1 = -4 sqrt(1 - m²/4)/sqrt(F) at m = 2 - 1e-13: measured <= 4e-8
        assert abs(z_inf - 1) < 1e-7
        # the leading term pi²/(2F): measured relative remainder 5.3e-3, 4.9e-4, 6.1e-5 at
        # F = 1e3, 1e4, 1e5 (O(1/F), the last from m = 2 - 1e-13), i.e. <= 5.3/F: 50/F
        assert abs((n_c / n_inf - 1) / (np.pi**2 / (2 * F)) - 1) < 50 / F
    n, z = localized_response(np.array([0.5, 1.0, 1.5]), 1e4, 1.0)
    assert np.all(np.diff(n) > 0) and np.all(np.diff(z) > 0)
    # z is linear in the end-shortening of one buckle
    assert abs((1 - z[1]) * 100 - 4 * np.sqrt(0.75)) < 5e-14  # measured 5.3e-15
