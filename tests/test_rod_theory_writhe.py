"""Writhe/twist/linking of sampled curves: closed forms, symmetry, Calugareanu, Fuller/Gauss."""

import numpy as np
import pytest
from nodes import piece_nodes
from scipy.integrate import quad, solve_ivp
from scipy.spatial.transform import Rotation

from rodcont.rod.localized import localized_position, localized_tangent, localized_writhe
from rodcont.rod.writhe import (
    Centreline,
    fuller_writhe,
    gauss_writhe,
    linking_number,
    piecewise_field,
    twist_from_frame,
    twist_from_quaternion,
)


def trefoil(u):
    """(2,3) torus knot on the torus of radii 2, 1; also returns dR/du and the torus normal."""
    R = np.stack(
        [(2 + np.cos(3 * u)) * np.cos(2 * u), (2 + np.cos(3 * u)) * np.sin(2 * u), np.sin(3 * u)],
        -1,
    )
    dR = np.stack(
        [
            -3 * np.sin(3 * u) * np.cos(2 * u) - 2 * (2 + np.cos(3 * u)) * np.sin(2 * u),
            -3 * np.sin(3 * u) * np.sin(2 * u) + 2 * (2 + np.cos(3 * u)) * np.cos(2 * u),
            3 * np.cos(3 * u),
        ],
        -1,
    )
    n = np.stack([np.cos(3 * u) * np.cos(2 * u), np.cos(3 * u) * np.sin(2 * u), np.sin(3 * u)], -1)
    return R, dR, n


def closed_curve(fun, pieces=60, p=8):
    u = piece_nodes(np.linspace(0, 2 * np.pi, pieces + 1), p)
    R = fun(u)
    R[-1] = R[0]
    return u, Centreline.from_nodes(u, R, degree=p)


def test_gauss_writhe_refines_close_pairs_only():
    # thin-tube (2,3) torus knot: strands 0.05 apart, pieces 0.42 long, so the 12-point rule
    # is off by 6.8e-5; refining the close pairs (5 h / d ~ 42 points) gives 5.3e-9 against
    # the whole double sum at 64 points per piece (itself within 3e-14 of 96 points)
    a = 0.05

    def thin(u):
        return np.stack(
            [
                (2 + a * np.cos(3 * u)) * np.cos(2 * u),
                (2 + a * np.cos(3 * u)) * np.sin(2 * u),
                a * np.sin(3 * u),
            ],
            -1,
        )

    _, c = closed_curve(thin, pieces=60, p=8)
    ref = gauss_writhe(c, closure="none", nq=64)
    assert abs(gauss_writhe(c, closure="none", nq=12) - ref) > 1e-5
    assert abs(gauss_writhe(c, closure="none", nq=12, max_nq=64) - ref) < 5e-8


def test_piecewise_field_reproduces_polynomials_and_splines():
    s = piece_nodes(np.linspace(0, 1, 5), 4)
    Y = np.stack([s**4 - s, 3 * s**2, np.ones_like(s)], -1)
    P = piecewise_field(s, Y, degree=4)
    x = np.linspace(0, 1, 37)
    # degree 4 reproduced exactly: values <= 3, measured 4.4e-16
    np.testing.assert_allclose(
        P(x), np.stack([x**4 - x, 3 * x**2, np.ones_like(x)], -1), rtol=0, atol=1e-14
    )
    S = piecewise_field(np.linspace(0, 1, 30), np.sin(np.linspace(0, 1, 30))[:, None])
    assert np.max(np.abs(S(x)[:, 0] - np.sin(x))) < 6e-11  # quintic spline: measured 5.6e-12
    with pytest.raises(ValueError):
        piecewise_field(np.linspace(0, 1, 6), np.zeros((6, 3)), degree=4)


@pytest.mark.parametrize("alpha", [0.3, 1.2, 2.0])
def test_fuller_helix_arc(alpha):
    # helix about e_z, tangent at constant angle alpha: Wr_F = (1 - cos alpha) * turns
    om, L = 3.0, 7.0
    s = piece_nodes(np.linspace(0, L, 41), 8)
    t = np.stack(
        [
            np.sin(alpha) * np.cos(om * s),
            np.sin(alpha) * np.sin(om * s),
            np.cos(alpha) * np.ones_like(s),
        ],
        -1,
    )
    R = np.stack(
        [
            np.sin(alpha) / om * np.sin(om * s),
            -np.sin(alpha) / om * np.cos(om * s),
            np.cos(alpha) * s,
        ],
        -1,
    )
    # measured with t given <= 8.9e-16 (writhe) and 4e-15 (margin); with t from R (degree-8
    # pieces differentiated) <= 3.3e-11 and 2.7e-12
    for c in (Centreline.from_nodes(s, R, t, degree=8), Centreline.from_nodes(s, R, degree=8)):
        res = fuller_writhe(c)
        assert res.valid
        assert abs(res.writhe - (1 - np.cos(alpha)) * om * L / (2 * np.pi)) < 3e-10
        assert abs(res.min_one_plus_cos - (1 + np.cos(alpha))) < 3e-11


def test_planar_closed_curves_have_zero_writhe():
    # circle and a non-convex planar curve, tilted out of the coordinate planes
    rot = Rotation.from_rotvec([0.3, -0.7, 0.2]).as_matrix()
    for fun in (
        lambda u: np.stack([np.cos(u), np.sin(u), 0 * u], -1),
        lambda u: np.stack(
            [(1 + 0.5 * np.cos(3 * u)) * np.cos(u), (1 + 0.5 * np.cos(3 * u)) * np.sin(u), 0 * u],
            -1,
        ),
    ):
        _, c = closed_curve(lambda u, fun=fun: fun(u) @ rot.T)
        assert abs(gauss_writhe(c, closure="none")) < 7e-13  # measured 8.8e-15, 6.9e-14


def test_achiral_space_curve_has_zero_writhe():
    # the "tennis-ball seam" is mapped onto itself by an improper rotation (S4): Wr = 0 exactly,
    # although the curve is not planar and the integrand does not vanish pointwise
    def seam(u, a=0.3, c=0.8):
        return np.stack(
            [np.cos(u) + a * np.cos(3 * u), np.sin(u) - a * np.sin(3 * u), c * np.sin(2 * u)], -1
        )

    _, cc = closed_curve(seam)
    # a chiral deformation of it does not have zero writhe (the test can fail)
    _, cd = closed_curve(lambda u: seam(u) + np.stack([0 * u, 0 * u, 0.3 * np.cos(u)], -1))
    assert abs(gauss_writhe(cc, closure="none")) < 2e-13  # measured 1.7e-14
    assert abs(gauss_writhe(cd, closure="none")) > 1e-3  # measured 1.4e-3


def test_trefoil_gauss_vs_fuller_closed_and_rotation_invariance():
    # Fuller (1978) for a closed curve: Wr = A/2pi - 1 (mod 2), A the area cut out by the
    # tangent indicatrix; (1/2pi) int (e_z x t).t'/(1 + e_z.t) is that area (mod 4 pi) / 2pi.
    u, c = closed_curve(lambda u: trefoil(u)[0], pieces=80)
    wr = gauss_writhe(c, closure="none")
    fw = fuller_writhe(c)
    assert fw.valid
    # measured: integer to 6e-14, doubling the pieces changes Wr (-3.518) by 7.2e-14, the
    # rigid motion by 9.8e-15, the mirror image by 0 (exactly -Wr)
    k = (wr - fw.writhe + 1) / 2
    assert abs(k - round(k)) < 6e-13
    assert abs(wr) > 1.0  # a trefoil is strongly writhed
    # converged: halving the mesh changes nothing at 7e-13
    _, c2 = closed_curve(lambda u: trefoil(u)[0], pieces=160)
    assert abs(gauss_writhe(c2, closure="none") - wr) < 7e-13
    rot = Rotation.from_rotvec([1.1, 0.4, -2.0]).as_matrix()
    _, cr = closed_curve(lambda u: trefoil(u)[0] @ rot.T + np.array([3.0, -1.0, 2.0]), pieces=80)
    assert abs(gauss_writhe(cr, closure="none") - wr) < 1e-13
    # mirror image: writhe changes sign
    _, cm = closed_curve(lambda u: trefoil(u)[0] * np.array([1, 1, -1]), pieces=80)
    assert abs(gauss_writhe(cm, closure="none") + wr) < 1e-13


@pytest.mark.parametrize("k", [0, 2, -1])
def test_calugareanu_closed_ribbon(k):
    pieces, p = 120, 8
    u = piece_nodes(np.linspace(0, 2 * np.pi, pieces + 1), p)
    R, dR, n = trefoil(u)
    t = dR / np.linalg.norm(dR, axis=1)[:, None]
    b = np.cross(t, n)
    d1 = np.cos(k * u)[:, None] * n + np.sin(k * u)[:, None] * b
    R[-1] = R[0]
    curve = Centreline.from_nodes(u, R, degree=p)
    edge = Centreline.from_nodes(u, R + 0.25 * d1, degree=p)
    lk = linking_number(curve, edge, nq=12)
    tw = twist_from_frame(u, t, d1, degree=p)
    wr = gauss_writhe(curve, closure="none")
    # measured (k = 0, 2, -1): integer to <= 1.6e-14, Tw + Wr = Lk to <= 8e-15, added
    # twist k to <= 1.3e-15
    assert abs(lk - round(lk)) < 2e-13
    assert abs(tw + wr - lk) < 1e-13
    # the twist of the added rotation is exactly k
    tw0 = twist_from_frame(u, t, n, degree=p)
    assert abs(tw - tw0 - k) < 2e-14


def _frame_quaternions(t, d1):
    d2 = np.cross(t, d1)
    mats = np.stack([d1, d2, t], axis=-1)  # columns d1, d2, d3
    qs = Rotation.from_matrix(mats).as_quat()  # (x, y, z, w)
    q = np.concatenate([qs[:, 3:], qs[:, :3]], axis=1)
    for i in range(1, len(q)):  # continuous sign
        if q[i] @ q[i - 1] < 0:
            q[i] = -q[i]
    return q


def test_quaternion_twist_matches_frame_twist():
    pieces, p = 60, 8
    u = piece_nodes(np.linspace(0, 2 * np.pi, pieces + 1), p)
    _, dR, n = trefoil(u)
    t = dR / np.linalg.norm(dR, axis=1)[:, None]
    ang = (2 * u + np.sin(u))[:, None]
    d1 = np.cos(ang) * n + np.sin(ang) * np.cross(t, n)
    q = _frame_quaternions(t, d1)
    tw_f = twist_from_frame(u, t, d1, degree=p)
    # measured 5.6e-16, 2.4e-15 (non-normalised), 1.8e-15 (straight rod)
    assert abs(twist_from_quaternion(u, q, degree=p) - tw_f) < 3e-14
    # non-normalised quaternions give the same twist
    scale = (1.0 + 0.3 * np.sin(5 * u))[:, None]
    assert abs(twist_from_quaternion(u, q * scale, degree=p) - tw_f) < 3e-14
    # a straight rod twisted by 2 pi n about z: q = (cos(pi n s), 0, 0, sin(pi n s))
    s = np.linspace(0, 1, 41)
    qz = np.stack([np.cos(np.pi * 2.7 * s), 0 * s, 0 * s, np.sin(np.pi * 2.7 * s)], -1)
    assert abs(twist_from_quaternion(s, qz) - 2.7) < 3e-14


@pytest.mark.parametrize("m", [0.1, 0.3, 1.0, 1.8])
def test_fuller_equals_gauss_on_localized_helix(m):
    b = np.sqrt(1 - m * m / 4)
    X = 30 / b
    # mesh graded towards the apex: for small m the Fuller integrand peaks there (1 + cos = m^2/2)
    s = piece_nodes(X * np.sinh(4 * np.linspace(-1, 1, 121)) / np.sinh(4), 8)
    c = Centreline.from_nodes(s, localized_position(s, m), localized_tangent(s, m), degree=8)
    fw = fuller_writhe(c)
    g = gauss_writhe(c, nq=10)
    # measured over m = 0.1 ... 1.8: margin 2.9e-16, Gauss - Fuller 4.9e-12, Gauss - closed
    # form 3.7e-12 (both at m = 0.1, the sharpest apex; <= 4.3e-14 at the others)
    assert fw.valid and abs(fw.min_one_plus_cos - m * m / 2) < 3e-15
    assert abs(g - fw.writhe) < 5e-11
    assert abs(g - localized_writhe(m)) < 4e-11


def _generic_clamped_curve():
    """Smooth non-symmetric open curve, tangent e_z at both ends, ends NOT on one vertical line."""

    def tangent(s):
        th = 1.3 * np.exp(-((s - 0.3) ** 2)) + 0.6 * np.exp(-4 * (s + 1.5) ** 2)
        ph = 1.7 * s + 0.4 * np.sin(2 * s)
        return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)

    X = 8.0
    s = piece_nodes(np.linspace(-X, X, 81), 8)
    sol = solve_ivp(
        lambda x, y: tangent(np.array([x]))[0],
        (-X, X),
        np.zeros(3),
        t_eval=s,
        method="DOP853",
        rtol=1e-13,
        atol=1e-14,
    )
    return s, sol.y.T, tangent(s)


def test_fuller_equals_gauss_on_generic_clamped_curve():
    s, R, t = _generic_clamped_curve()
    assert np.hypot(*(R[-1] - R[0])[:2]) > 0.1  # ends off a common axis
    c = Centreline.from_nodes(s, R, t, degree=8)
    fw = fuller_writhe(c)
    g = gauss_writhe(c, nq=10)
    assert fw.valid
    assert abs(fw.writhe) > 0.05  # measured 0.345
    # measured 3.3e-13; rotations 2.9e-14 (about e_z), 2.4e-13 (curve and axis), Fuller 0
    assert abs(g - fw.writhe) < 3e-12
    # rotation about the clamp axis leaves both unchanged
    rz = Rotation.from_rotvec([0, 0, 0.77]).as_matrix()
    cr = Centreline.from_nodes(s, R @ rz.T, t @ rz.T, degree=8)
    assert abs(gauss_writhe(cr, nq=10) - g) < 3e-13
    # rotating curve and closure axis together leaves the closed writhe unchanged
    r3 = Rotation.from_rotvec([0.5, 1.0, -0.3]).as_matrix()
    c3 = Centreline.from_nodes(s, R @ r3.T, t @ r3.T, degree=8)
    assert abs(gauss_writhe(c3, axis=r3 @ np.array([0, 0, 1.0]), nq=10) - g) < 3e-12
    assert abs(fuller_writhe(c3, axis=r3 @ np.array([0, 0, 1.0])).writhe - fw.writhe) < 1e-13


def test_closure_terms_against_direct_quadrature():
    # the closed-form half-line contribution vs scipy.quad over the half-lines
    s, R, t = _generic_clamped_curve()
    c = Centreline.from_nodes(s, R, t, degree=8)
    closure = gauss_writhe(c, nq=10) - gauss_writhe(c, closure="none", nq=10)
    x, w, _ = c.quadrature(10)
    Rq, Tq = c.R(x), c.R.derivative()(x)
    R0, RL, ez = R[0], R[-1], np.array([0, 0, 1.0])

    def k(R1, T1, R2):
        r = R1 - R2
        return np.cross(T1, ez) @ r / np.linalg.norm(r) ** 3

    vals = []
    for R1, T1 in zip(Rq[::7], Tq[::7], strict=True):
        up = quad(lambda u, R1=R1, T1=T1: k(R1, T1, RL + u * ez), 0, np.inf, epsabs=1e-13)[0]
        lo = quad(lambda u, R1=R1, T1=T1: k(R1, T1, R0 - u * ez), 0, np.inf, epsabs=1e-13)[0]
        vals.append(up + lo)
    # compare pointwise via the same code path: recompute closed-form density at those nodes
    direct = np.array(vals)
    # closed form density (duplicated here independently of the module)
    dens = []
    for R1, T1 in zip(Rq[::7], Tq[::7], strict=True):
        dL, d0 = R1 - RL, R1 - R0
        nL, n0 = np.linalg.norm(dL), np.linalg.norm(d0)
        dens.append(
            (dL[0] * T1[1] - dL[1] * T1[0]) / (nL * (nL - dL[2]))
            + (d0[0] * T1[1] - d0[1] * T1[0]) / (n0 * (n0 + d0[2]))
        )
    # values <= 0.013, some ~1e-34: measured 1.7e-18; quad is asked for epsabs 1e-13 on each
    # of the two half-lines, so 2e-13 is the reference's own accuracy
    np.testing.assert_allclose(direct, dens, rtol=0, atol=2e-13)
    # and the module's total closure term is (1/2pi) int of that density
    full = []
    for R1, T1 in zip(Rq, Tq, strict=True):
        dL, d0 = R1 - RL, R1 - R0
        nL, n0 = np.linalg.norm(dL), np.linalg.norm(d0)
        full.append(
            (dL[0] * T1[1] - dL[1] * T1[0]) / (nL * (nL - dL[2]))
            + (d0[0] * T1[1] - d0[1] * T1[0]) / (n0 * (n0 + d0[2]))
        )
    assert abs(closure - w @ np.array(full) / (2 * np.pi)) < 2e-16  # 0.0025: measured 1.9e-17


def test_fuller_flags_tangent_through_minus_ez():
    # planar elastica loop (the m -> 0 limit of the localized helix): t passes through -e_z
    x = piece_nodes(np.linspace(-25, 25, 101), 8)
    th = 4 * np.arctan(np.exp(x))  # 1 - cos(theta) = 2 sech^2 x, theta(0) = pi
    t = np.stack([np.sin(th), 0 * x, np.cos(th)], -1)
    sol = solve_ivp(
        lambda s, y: [np.sin(4 * np.arctan(np.exp(s))), 0, np.cos(4 * np.arctan(np.exp(s)))],
        (x[0], x[-1]),
        [0, 0, 0],
        t_eval=x,
        rtol=1e-12,
        atol=1e-13,
    )
    c = Centreline.from_nodes(x, sol.y.T, t, degree=8)
    fw = fuller_writhe(c)
    assert not fw.valid and fw.min_one_plus_cos < 1e-6 and abs(fw.s_at_min) < 0.1
    # the closed planar curve has zero Gauss writhe (measured 0: every term vanishes)
    assert abs(gauss_writhe(c)) < 1e-14


def test_gauss_writhe_n2000_spline():
    # 2000 spline nodes (about 1 s; the cost is measured, not asserted: docs/rod_theory.md)
    m = 1.0
    b = np.sqrt(1 - m * m / 4)
    s = np.linspace(-30 / b, 30 / b, 2001)
    c = Centreline.from_nodes(s, localized_position(s, m))  # default quintic spline
    g = gauss_writhe(c)
    assert abs(g - localized_writhe(m)) < 5e-12  # measured 4.9e-13


def _pole_family_curve(c):
    """Clamped curve whose tangent passes beside -e_z at distance ~c (exactly through it at c=0).

    t = Rz(gamma) Rx(beta) (sin alpha, 0, cos alpha) with alpha = 4 arctan(e^s) (a full turn),
    beta = c sech(s), gamma = 1.5 tanh(s): non-planar, so no self-crossing near c = 0.
    """

    def tangent(s):
        al, be, ga = 4 * np.arctan(np.exp(s)), c / np.cosh(s), 1.5 * np.tanh(s)
        v = np.stack([np.sin(al), -np.sin(be) * np.cos(al), np.cos(be) * np.cos(al)], -1)
        cg, sg = np.cos(ga), np.sin(ga)
        return np.stack([cg * v[:, 0] - sg * v[:, 1], sg * v[:, 0] + cg * v[:, 1], v[:, 2]], -1)

    X = 25.0
    s = piece_nodes(X * np.sinh(3 * np.linspace(-1, 1, 161)) / np.sinh(3), 8)
    sol = solve_ivp(
        lambda x, y: tangent(np.array([x]))[0],
        (-X, X),
        np.zeros(3),
        t_eval=s,
        method="DOP853",
        rtol=1e-13,
        atol=1e-14,
    )
    return Centreline.from_nodes(s, sol.y.T, tangent(s), degree=8)


def test_fuller_jumps_by_two_at_minus_ez_while_gauss_is_continuous():
    res = {}
    for c in (0.3, 0.1, -0.1, -0.3):
        cc = _pole_family_curve(c)
        res[c] = (fuller_writhe(cc), gauss_writhe(cc, nq=10))
    for fw, g in res.values():
        k = (g - fw.writhe) / 2
        assert abs(k - round(k)) < 1e-10  # Gauss - Fuller is even: measured <= 1.2e-11
    # Gauss varies smoothly through c = 0 (no self-crossing), Fuller jumps by 2 there
    g = {c: v[1] for c, v in res.items()}
    f = {c: v[0].writhe for c, v in res.items()}
    assert abs(g[0.1] - g[-0.1]) < 0.1 and abs((g[0.3] - g[0.1]) - (g[-0.1] - g[-0.3])) < 0.05
    assert abs(abs(f[0.1] - f[-0.1]) - 2) < 0.1
    assert round((g[0.1] - f[0.1]) / 2) != round((g[-0.1] - f[-0.1]) / 2)
    # the diagnostic shrinks like c^2 as the tangent approaches -e_z
    assert res[0.1][0].min_one_plus_cos < 0.006 < res[0.3][0].min_one_plus_cos
