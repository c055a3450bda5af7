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


def _balance_solution(s, theta, rho, K0, eps):
    """The strand's unknowns solved from the balance laws alone (not from ply_state's formulas).

    Helix geometry with analytic derivatives; unknowns x = (M3, F_r, F_phi, F_z, P) with
    F = F_r e_r + F_phi e_phi + F_z e_z constant in the moving frame, M = K0 t x t' + M3 t,
    p = P e_r. Equations at every s: F' + p = 0, M' + t x F = 0, and the free loop part with
    the partner point (pi rotation about the ply axis, F -> -R_pi F, M -> -R_pi M):
    F(L-s) = F(s), M(L-s) - M(s) + (R(L-s) - R(s)) x F(s) = 0. Least squares over all s;
    returns x, the rank, the largest residual and ``f = K0 kappa^2/2 + F.t`` (the tail tension
    from H(ply) = H(tail), both with the same K3 tau^2/2)."""
    om = eps * np.sin(theta) / rho
    c, sn, cs = np.cos(theta), np.sin(om * s), np.cos(om * s)
    z0 = 0 * s
    R = np.stack([rho * cs, rho * sn, c * s], -1)
    t = np.stack([-rho * om * sn, rho * om * cs, c + z0], -1)
    dt = np.stack([-rho * om**2 * cs, -rho * om**2 * sn, z0], -1)
    ddt = np.stack([rho * om**3 * sn, -rho * om**3 * cs, z0], -1)
    frame = np.stack(
        [np.stack([cs, sn, z0], -1), np.stack([-sn, cs, z0], -1), np.stack([z0, z0, z0 + 1], -1)],
        -1,
    )  # (len, 3, 3): e_r, e_phi, e_z
    dframe = np.stack([om * frame[:, :, 1], -om * frame[:, :, 0], 0 * frame[:, :, 2]], -1)
    Rpi = np.diag([-1.0, -1.0, 1.0])
    A = np.zeros((len(s), 4, 3, 5))
    b = np.zeros((len(s), 4, 3))
    A[:, 0, :, 1:4], A[:, 0, :, 4] = dframe, frame[:, :, 0]
    A[:, 1, :, 0] = dt
    A[:, 1, :, 1:4] = np.cross(t[:, :, None], frame, axis=1)
    b[:, 1] = -K0 * np.cross(t, ddt)
    A[:, 2, :, 1:4] = -np.einsum("ij,sjk->sik", Rpi, frame) - frame
    A[:, 3, :, 0] = -t @ Rpi.T - t
    A[:, 3, :, 1:4] = np.cross((R @ Rpi.T - R)[:, :, None], frame, axis=1)
    M0 = K0 * np.cross(t, dt)
    b[:, 3] = M0 @ Rpi.T + M0
    A, b = A.reshape(-1, 5), b.ravel()
    x, _, rank, _ = np.linalg.lstsq(A, b, rcond=None)
    F = frame @ x[1:4]
    f = 0.5 * K0 * np.sum(dt * dt, axis=1) + np.sum(F * t, axis=1)
    return x, rank, np.max(np.abs(A @ x - b)), f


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
    np.testing.assert_allclose(
        np.linalg.norm(dt, axis=1), np.sin(theta) ** 2 / rho, rtol=1e-14, atol=0
    )
    np.testing.assert_allclose(
        np.sum(M * t, axis=1), K3 * ply_twist_rate(theta, rho, K0, K3, eps), rtol=1e-14, atol=0
    )
    # Independent route: the unknowns from the balance laws (a linear least-squares problem
    # with a unique solution), then the tension from the Hamiltonian of those fields, against
    # the closed forms. Measured (three cases): residual <= 3.3e-15, M3, F_phi, P <= 4.7e-15
    # relative, F_r, F_z <= 3e-16 of F_phi, f <= 1.3e-15 relative: 5e-14.
    x, rank, res, f_bal = _balance_solution(s, theta, rho, K0, eps)
    assert rank == 5 and res < 5e-14 * K0 / rho**2
    M3, F_r, F_phi, F_z, P = x
    for got, ref in (
        (M3, K3 * ply_twist_rate(theta, rho, K0, K3, eps)),
        (M3, st["M3"]),
        (F_phi, st["F_phi"]),
        (P, st["P"]),
    ):
        assert abs(got / ref - 1) < 5e-14
    assert abs(F_r) < 5e-14 * abs(F_phi) and abs(F_z) < 5e-14 * abs(F_phi)
    f = ply_force(theta) * K0 / rho**2
    assert np.max(np.abs(f_bal / f - 1)) < 5e-14
    # H in the ply (from ply_state's fields) equals H of the straight tail, K3 tau^2/2 + f
    H_ply = 0.5 * K0 * np.sum(dt * dt, axis=1) + 0.5 * st["M3"] ** 2 / K3 + np.sum(F * t, axis=1)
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
        L, th0, rho, eps
    )

    def V_of_l(l, th):
        tau = 2 * np.pi * (n - ply_writhe(l, th, rho, eps)) / L
        return 0.5 * K0 * np.sin(th) ** 4 / rho**2 * l + 0.5 * K3 * tau**2 * L - f * (L - l)

    def V(th):
        r = minimize_scalar(
            V_of_l, bounds=(0, L), args=(th,), method="bounded", options={"xatol": 1e-10}
        )
        return r.fun

    r = minimize_scalar(V, bounds=(0.05, 0.75), method="bounded", options={"xatol": 1e-11})
    th = r.x
    l_opt = minimize_scalar(
        V_of_l, bounds=(0, L), args=(th,), method="bounded", options={"xatol": 1e-10}
    ).x
    assert 0.05 * L < l_opt < 0.95 * L  # interior minimum: a genuine ply
    # measured 5.6e-10-9.1e-10 in theta and 4.9e-9-2.9e-8 relative in tau (the bounded
    # minimiser's accuracy in a flat valley, ~sqrt(eps) of V): 1e-8 and 3e-7
    assert abs(ply_theta(f, K0, rho) - th) < 1e-8
    tau = 2 * np.pi * (n - ply_writhe(l_opt, th, rho, eps)) / L
    assert abs(tau / ply_twist_rate(th, rho, K0, K3, eps) - 1) < 3e-7


def closed_ply(h, theta, rho=1.0, eps=1, a=2.0, p=8):
    """Closed curve: two strands of an exact uniform ply on z in [0, h], joined by end caps."""
    k = eps * np.tan(theta) / rho
    nA = max(2, int(np.ceil(h * abs(k) / (2 * np.pi) * 10)), int(np.ceil(h / np.cos(theta) / rho)))
    z = piece_nodes(np.linspace(0, h, nA + 1), p)
    v = piece_nodes(np.linspace(0, np.pi, 9), p)
    segs = [
        (z, rho + 0 * z, z),
        (v, rho * np.cos(v), h + a * np.sin(v)),
        (z, -rho + 0 * z, h - z),
        (v, -rho * np.cos(v), -a * np.sin(v)),
    ]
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
    # measured 4.4e-10, 1.6e-9, 1e-12 relative (quadrature of the caps' interaction): 2e-8
    assert abs((w5 - w3) / ply_writhe(dL, theta, rho, eps) - 1) < 2e-8
    assert np.sign(w5) == -eps  # right-handed ply: negative writhe


def test_closed_form_vs_paper_fit():
    th = np.linspace(1e-3, 0.6, 600)
    ratio = ply_force(th) / paper_fit(th)
    # small angle: the Taylor series of sin^4(1/2 + sec 2theta), worked out by hand from
    # sin^2 = th^2 - th^4/3 + 2 th^6/45 and sec x = 1 + x^2/2 + 5 x^4/24: 3/2 th^4 + th^6
    # + 23/10 th^8 + c th^10 (c = 3.546 by mpmath), so the three-term series is off by
    # 2.36 th^6 relative: bound 3 th^6 plus rounding (measured 2.37 th^6 at 0.01 and 0.05)
    for t in (1e-3, 0.01, 0.05):
        series = 1.5 * t**4 + t**6 + 2.3 * t**8
        assert abs(ply_force(t) / series - 1) < 3 * t**6 + 1e-15
    # ratio[0]: theta = 1e-3 with the same series (measured 0)
    assert abs(ratio[0] - (1.5 + 1e-6 + 2.3e-12) / PAPER_FIT_COEFFICIENT) < 1e-14
    # the fit and the closed form cross once, near theta = 0.344, and differ by > 40% at 0.6
    cross = th[np.nonzero(np.diff(np.sign(ratio - 1)))[0]]
    assert cross.size == 1 and 0.34 < cross[0] < 0.35
    assert ratio[-1] > 1.4


def test_inversion_and_domain():
    for theta in (0.1, 0.4, 0.7):
        # measured 0, 1.4e-17, 0 (brentq to 4 eps relative): 1e-15
        assert abs(ply_theta(ply_force(theta) * 3.0 / 0.5**2, 3.0, 0.5) - theta) < 1e-15
    with pytest.raises(ValueError):
        ply_force(np.pi / 4)
