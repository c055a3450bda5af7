"""Uniform ply: equilibrium residuals, loop-part balance, energy minimisation, Gauss writhe, fit."""

import numpy as np
import pytest
from nodes import piece_nodes
from scipy.optimize import minimize_scalar

from rodcont.rod.ply import (
    PAPER_FIT_COEFFICIENT,
    paper_fit,
    ply_force,
    ply_state,
    ply_strand,
    ply_theta,
    ply_twist_rate,
    ply_writhe,
)
from rodcont.rod.writhe import Centreline, gauss_writhe

EZ = np.array([0.0, 0.0, 1.0])




def _strand_fields(s, theta, rho, K0, K3, eps):
    """Fields on strand 0 from the helix geometry (analytic derivatives) and ply_state.

    Returns t, t', M, M', F, F', p with M = K0 t x t' + M3 t, F = F_phi e_phi, p = P e_r.
    """
    st = ply_state(theta, rho, K0, K3, eps)
    om = eps * np.sin(theta) / rho
    c, sn, cs = np.cos(theta), np.sin(om * s), np.cos(om * s)
    z0 = 0 * s
    R = np.stack([rho * cs, rho * sn, c * s], -1)
    # |R| <= 20: measured difference 0 (same arithmetic); 1e-13 is ~20 ulp of |R|
    np.testing.assert_allclose(R, ply_strand(s, theta, rho, eps), rtol=0, atol=1e-13)
    t = np.stack([-rho * om * sn, rho * om * cs, c + z0], -1)
    dt = np.stack([-rho * om**2 * cs, -rho * om**2 * sn, z0], -1)
    ddt = np.stack([rho * om**3 * sn, -rho * om**3 * cs, z0], -1)
    e_r = np.stack([cs, sn, z0], -1)
    e_phi = np.stack([-sn, cs, z0], -1)
    M = K0 * np.cross(t, dt) + st["M3"] * t
    dM = K0 * np.cross(t, ddt) + st["M3"] * dt
    F = st["F_phi"] * e_phi
    dF = -st["F_phi"] * om * e_r
    p = st["P"] * e_r
    return st, R, t, dt, M, dM, F, dF, p


@pytest.mark.parametrize("theta,eps", [(0.2, 1), (0.45, -1), (0.65, 1)])
def test_strand_equilibrium_and_hamiltonian(theta, eps):
    rho, K0, K3 = 1.3, 2.0, 1.7
    s = np.linspace(0, 20, 41)
    st, R, t, dt, M, dM, F, dF, p = _strand_fields(s, theta, rho, K0, K3, eps)
    # balance laws M' + t x F = 0, F' + p = 0 (measured <= 1.9e-16 of the scales: 1e-14)
    assert np.max(np.abs(dM + np.cross(t, F))) < 1e-14 * K0 / rho**2
    assert np.max(np.abs(dF + p)) < 1e-14 * K0 / rho**3
    assert st["P"] > 0
    # curvature and twist (measured relative errors <= 4.1e-16 over the three cases: 1e-14)
    np.testing.assert_allclose(np.linalg.norm(dt, axis=1), np.sin(theta) ** 2 / rho, rtol=1e-14,
                               atol=0)
    np.testing.assert_allclose(np.sum(M * t, axis=1),
                               K3 * ply_twist_rate(theta, rho, K0, K3, eps), rtol=1e-14, atol=0)
    # H in the ply (computed from the fields) equals H of the straight tail, K3 tau^2/2 + f
    H_ply = 0.5 * K0 * np.sum(dt * dt, axis=1) + 0.5 * st["M3"] ** 2 / K3 + np.sum(F * t, axis=1)
    f = ply_force(theta) * K0 / rho**2
    # measured relative error <= 2.8e-16: 1e-14
    np.testing.assert_allclose(H_ply, 0.5 * st["M3"] ** 2 / K3 + f, rtol=1e-14, atol=0)
    assert abs(st["f"] - f) < 1e-14 * f  # measured <= 3.3e-16 relative


@pytest.mark.parametrize("theta,eps", [(0.3, 1), (0.55, -1)])
def test_loop_part_balance_with_partner_strand(theta, eps):
    # partner of strand point s (rod coordinate L - s) is the pi rotation about the ply axis;
    # the symmetric solution has F(L-s) = -Rpi F(s), M(L-s) = -Rpi M(s).  The rod beyond the cut
    # (loop side) is free: F(L-s) - F(s) = 0 and M(L-s) - M(s) + (R(L-s) - R(s)) x F(s) = 0.
    rho, K0, K3 = 0.8, 1.0, 1.5
    s = np.linspace(0, 10, 21)
    _, R, t, dt, M, _, F, _, p = _strand_fields(s, theta, rho, K0, K3, eps)
    Rpi = np.diag([-1.0, -1.0, 1.0])
    R2, F2, M2 = R @ Rpi.T, -F @ Rpi.T, -M @ Rpi.T
    # |R| <= 10: measured <= 3.3e-16 (F: exactly 0); 1e-14 is ~50 ulp of |R|
    np.testing.assert_allclose(ply_strand(s, theta, rho, eps, strand=1), R2, rtol=0, atol=1e-14)
    assert np.max(np.abs(F2 - F)) < 1e-14
    res = M2 - M + np.cross(R2 - R, F)
    assert np.max(np.abs(res)) < 1e-14 * K0 / rho  # measured <= 3.6e-16 of K0 / rho
    # contact force on the partner points from the partner towards the point (repulsive)
    assert np.all(np.sum(p * (R - R2), axis=1) > 0)


@pytest.mark.parametrize("K3_over_K0", [0.7, 1.5, 3.0])
def test_energy_minimisation_reproduces_force_and_twist(K3_over_K0):
    # Independent derivation: minimise E - f Z over (ply length l, theta) at fixed link n,
    # E = K0 kappa^2 l/2 + K3 tau^2 L/2, Z = L - l, n = tau L/(2 pi) + Wr_ply(l, theta).
    K0, rho, L, f = 1.0, 1.0, 4000.0, 0.05
    K3 = K3_over_K0 * K0
    eps = -1
    # choose n so that about half the rod is plied (uses the formulas only to set the problem up)
    th0 = ply_theta(f, K0, rho)
    n = abs(ply_twist_rate(th0, rho, K0, K3, eps)) * L / (2 * np.pi) + 0.5 * ply_writhe(
        L, th0, rho, eps)

    def V_of_l(l, th):
        tau = 2 * np.pi * (n - ply_writhe(l, th, rho, eps)) / L
        return 0.5 * K0 * np.sin(th) ** 4 / rho**2 * l + 0.5 * K3 * tau**2 * L - f * (L - l)

    def V(th):
        r = minimize_scalar(V_of_l, bounds=(0, L), args=(th,), method="bounded",
                            options={"xatol": 1e-10})
        return r.fun

    r = minimize_scalar(V, bounds=(0.05, 0.75), method="bounded", options={"xatol": 1e-11})
    th = r.x
    l_opt = minimize_scalar(V_of_l, bounds=(0, L), args=(th,), method="bounded",
                            options={"xatol": 1e-10}).x
    assert 0.05 * L < l_opt < 0.95 * L  # interior minimum: a genuine ply
    assert abs(ply_theta(f, K0, rho) - th) < 1e-6
    tau = 2 * np.pi * (n - ply_writhe(l_opt, th, rho, eps)) / L
    assert abs(tau / ply_twist_rate(th, rho, K0, K3, eps) - 1) < 1e-6


def closed_ply(h, theta, rho=1.0, eps=1, a=2.0, p=8):
    """Closed curve: two strands of an exact uniform ply on z in [0, h], joined by end caps."""
    k = eps * np.tan(theta) / rho
    nA = max(2, int(np.ceil(h * abs(k) / (2 * np.pi) * 10)), int(np.ceil(h / np.cos(theta) / rho)))
    z = piece_nodes(np.linspace(0, h, nA + 1), p)
    v = piece_nodes(np.linspace(0, np.pi, 9), p)
    segs = [(z, rho + 0 * z, z), (v, rho * np.cos(v), h + a * np.sin(v)),
            (z, -rho + 0 * z, h - z), (v, -rho * np.cos(v), -a * np.sin(v))]
    S, X, Z, off = [], [], [], 0.0
    for i, (u, x, zz) in enumerate(segs):
        sl = slice(0 if i == 0 else 1, None)
        S.append(u[sl] - u[0] + off)
        X.append(x[sl])
        Z.append(zz[sl])
        off += u[-1] - u[0]
    S, X, Z = np.concatenate(S), np.concatenate(X), np.concatenate(Z)
    R = np.stack([X * np.cos(k * Z), X * np.sin(k * Z), Z], -1)
    R[-1] = R[0]
    return Centreline.from_nodes(S, R, degree=p)


@pytest.mark.parametrize("theta,eps", [(0.2, 1), (0.5, -1), (0.7, 1)])
def test_ply_writhe_by_gauss_integral(theta, eps):
    # finite size: the end caps contribute a constant; differencing two plies whose lengths differ
    # by whole turns removes it (and the cap-ply interaction, which decays fast).
    rho = 1.0
    per = 2 * np.pi * rho / np.tan(theta)
    w3, w5 = (gauss_writhe(closed_ply(j * per, theta, rho, eps), closure="none") for j in (3, 5))
    dL = 2 * 2 * per / np.cos(theta)  # both strands
    assert abs((w5 - w3) / ply_writhe(dL, theta, rho, eps) - 1) < 1e-7
    assert np.sign(w5) == -eps  # right-handed ply: negative writhe


def test_closed_form_vs_paper_fit():
    th = np.linspace(1e-3, 0.6, 600)
    ratio = ply_force(th) / paper_fit(th)
    # small angle: 3/2 theta^4 + theta^6
    assert abs(ply_force(1e-3) / 1e-12 - 1.5) < 1e-5
    assert abs((ply_force(0.05) - 1.5 * 0.05**4) / 0.05**6 - 1) < 0.01
    assert abs(ratio[0] - 1.5 / PAPER_FIT_COEFFICIENT) < 1e-5
    # the fit and the closed form cross once, near theta = 0.344, and differ by > 40% at 0.6
    cross = th[np.nonzero(np.diff(np.sign(ratio - 1)))[0]]
    assert cross.size == 1 and 0.34 < cross[0] < 0.35
    assert ratio[-1] > 1.4


def test_inversion_and_domain():
    for theta in (0.1, 0.4, 0.7):
        assert abs(ply_theta(ply_force(theta) * 3.0 / 0.5**2, 3.0, 0.5) - theta) < 1e-12
    with pytest.raises(ValueError):
        ply_force(np.pi / 4)
