"""Midpoint (half-rod) symmetry conditions: straight twisted rod and a truncated localized helix."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from rodcont.rod.localized import localized_writhe
from rodcont.rod.symmetry import (
    clamp_quaternion,
    midpoint_quaternion,
    midpoint_residuals,
    mirror_half_rod,
    qmul,
    symmetry_axis,
)
from rodcont.rod.writhe import Centreline, fuller_writhe, twist_from_quaternion

EZ = np.array([0.0, 0.0, 1.0])


def _rotate(q, v):
    """Rotate vectors v by unit quaternions q (d = q v q*)."""
    qv = np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)
    qc = q * np.array([1, -1, -1, -1])
    return qmul(qmul(q, qv), qc)[..., 1:]


@pytest.mark.parametrize("n", [0.0, 0.37, 1.0, 2.7, -1.3])
def test_straight_twisted_rod(n):
    L, f, K3 = 2.0, 3.0, 1.4
    tau = 2 * np.pi * n / L
    s = np.linspace(0, L, 41)
    q = np.stack([np.cos(np.pi * n * s / L), 0 * s, 0 * s, np.sin(np.pi * n * s / L)], -1)
    R = np.stack([0 * s, 0 * s, s], -1)
    t = np.tile(EZ, (s.size, 1))
    F = f * t
    M = K3 * tau * t
    # |q| = 1: measured difference 0 (the default rtol 1e-5 made atol moot: now rtol=0)
    np.testing.assert_allclose(q[-1], clamp_quaternion(n), rtol=0, atol=1e-15)
    assert abs(twist_from_quaternion(s, q) - n) < 2e-14  # measured <= 1.8e-15
    mid = 20
    res = midpoint_residuals(n, L, R[mid], q=q[mid], t=t[mid], F=F[mid], M=M[mid])
    for v in res.values():
        assert np.max(np.abs(v)) < 2e-15  # measured <= 1.1e-16
    # d1 at the midpoint is the symmetry axis
    np.testing.assert_allclose(
        _rotate(q[mid], np.array([1.0, 0, 0])), symmetry_axis(n), rtol=0, atol=2e-15
    )  # measured <= 1.1e-16
    # the mirror of the first half is the second half
    sm, mir = mirror_half_rod(
        n,
        L,
        L,
        s[: mid + 1],
        {
            "R": R[: mid + 1],
            "t": t[: mid + 1],
            "F": F[: mid + 1],
            "M": M[: mid + 1],
            "q": q[: mid + 1],
        },
    )
    np.testing.assert_allclose(sm, s[mid:][::-1], rtol=0, atol=3e-15)  # s <= 2: measured 2.2e-16
    for key, full in (("R", R), ("t", t), ("F", F), ("M", M), ("q", q)):
        # values <= 12: measured <= 8.9e-16
        np.testing.assert_allclose(mir[key], full[mid:][::-1], rtol=0, atol=1e-14, err_msg=key)


def test_midpoint_quaternion_conditions_are_equivalent():
    rng = np.random.default_rng(1)
    for _ in range(20):
        n, beta = rng.uniform(-3, 3), rng.uniform(-4, 4)
        q = midpoint_quaternion(n, beta)
        for sign in (1, -1):
            r = midpoint_residuals(n, 0.0, np.zeros(3), q=sign * q, t=_rotate(q, EZ))
            # measured <= 2.2e-16 and 1.7e-16
            assert np.max(np.abs(r["q"])) < 3e-15 and np.max(np.abs(r["q_full"])) < 3e-15
            assert abs(r["t"][0]) < 2e-15  # t is normal to the axis
        # n -> n + 1 swaps a -> -a: the same q no longer satisfies the conditions unless beta...
        r1 = midpoint_residuals(n + 1, 0.0, np.zeros(3), q=q)
        assert np.max(np.abs(r1["q"])) > 1e-3 or abs(np.sin(beta / 2)) < 1e-3
        # a generic quaternion violates both forms
        g = rng.normal(size=4)
        g /= np.linalg.norm(g)
        rg = midpoint_residuals(n, 0.0, np.zeros(3), q=g)
        assert np.max(np.abs(rg["q"])) > 1e-6 and np.max(np.abs(rg["q_full"])) > 1e-6
        # rank 2: q_full vanishes exactly when the two scalar equations do
        qq = midpoint_quaternion(n, beta) + 1e-3 * rng.normal(size=4)
        rr = midpoint_residuals(n, 0.0, np.zeros(3), q=qq)
        # measured <= 1.6e-13 relative (residuals ~1e-3: cancellation)
        assert np.linalg.norm(rr["q_full"]) == pytest.approx(
            2 * np.linalg.norm(rr["q"]), rel=2e-12, abs=0
        )


def _localized_helix_with_frame(m, k3, X, npts):
    """Truncated localized helix (K0 = f = 1) with its material frame, integrated from the apex.

    The apex frame is chosen with d1 along the symmetry axis (e_y there). Returns arc length from
    the clamp at s = 0, and R, t, M, F, q, everything rotated about e_z so that q(0) = 1 to leading
    order and shifted so that R(0) is near the origin.
    """
    c = m * m / 2 - 1
    sn = np.sqrt(1 - c * c)
    t0 = np.array([sn, 0.0, c])
    M0 = np.cross(t0, np.array([0.0, sn * m / (1 + c), 0.0])) + m * t0
    # apex position from the moment relation R x e_z = e_z m - M (tails on the z axis)
    R0 = np.array([M0[1], -M0[0], 0.0])
    d1 = np.array([0.0, 1.0, 0.0])
    q0 = Rotation.from_matrix(np.stack([d1, np.cross(t0, d1), t0], axis=1)).as_quat()
    q0 = np.concatenate([q0[3:], q0[:3]])
    tau = m / k3

    def rhs(x, y):
        t, M, q = y[:3], y[3:6], y[9:13]
        dt = np.cross(M, t)
        om = np.cross(t, dt) + tau * t  # spatial Darboux vector of the material frame
        dq = 0.5 * qmul(np.concatenate([[0.0], om]), q)
        return np.concatenate([dt, np.cross(EZ, t), t, dq])

    y0 = np.concatenate([t0, M0, R0, q0])
    xs = np.linspace(0, X, npts)
    fw = solve_ivp(rhs, (0, X), y0, t_eval=xs, method="DOP853", rtol=1e-13, atol=1e-15)
    bw = solve_ivp(rhs, (0, -X), y0, t_eval=-xs, method="DOP853", rtol=1e-13, atol=1e-15)
    x = np.concatenate([-xs[::-1], xs[1:]])
    Y = np.concatenate([bw.y[:, ::-1], fw.y[:, 1:]], axis=1).T
    t, M, R, q = Y[:, :3], Y[:, 3:6], Y[:, 6:9], Y[:, 9:13]
    q /= np.linalg.norm(q, axis=1)[:, None]
    # rotate about e_z so that the clamp frame at s = 0 is the identity (to O(e^{-bX}))
    half = np.arctan2(q[0, 3], q[0, 0])
    qrot = np.array([np.cos(half), 0, 0, -np.sin(half)])
    Rz = Rotation.from_quat([0, 0, -np.sin(half), np.cos(half)]).as_matrix()
    q = qmul(qrot, q)
    t, M, R = t @ Rz.T, M @ Rz.T, R @ Rz.T
    Z = R[-1, 2] - R[0, 2]
    R = R - np.array([0.0, 0.0, R[0, 2]])
    F = np.tile(EZ, (x.size, 1))
    return x + X, R, t, M, F, q, Z


@pytest.mark.parametrize("m,k3", [(1.0, 1.3), (1.6, 0.8)])
def test_symmetric_localized_helix_midpoint_and_clamp_angle(m, k3):
    b = np.sqrt(1 - m * m / 4)
    X = 12 / b
    s, R, t, M, F, q, Z = _localized_helix_with_frame(m, k3, X, 601)
    L = 2 * X
    mid = s.size // 2
    assert abs(s[mid] - L / 2) < 1e-13  # measured 0 (L ~ 30)
    # n from Calugareanu with Fuller's writhe (valid here: 1 + cos theta >= m^2/2)
    tw = m / k3 * L / (2 * np.pi)
    fw = fuller_writhe(Centreline.from_nodes(s, R, t))
    assert fw.valid
    assert abs(fw.writhe - localized_writhe(m)) < 3e-10  # measured 2.3e-11 (spline of 601)
    n = tw + fw.writhe
    # truncation at |x| = X: the ends deviate from the clamp axis by O(e^{-bX})
    trunc = 20 * np.exp(-b * X)  # measured 1.7 exp(-bX)
    # the continuous quaternion field ends at the clamp rotation 2 pi n (not only mod 1): the
    # rotation angle about e_z agrees to integration accuracy (measured 5.6e-11), the tilt is
    # the truncation
    assert np.max(np.abs(q[-1, [0, 3]] - clamp_quaternion(n)[[0, 3]])) < 6e-10
    assert np.max(np.abs(q[-1] - clamp_quaternion(n))) < trunc
    assert abs(twist_from_quaternion(s, q) - tw) < 3e-12  # measured 2.3e-13
    res = midpoint_residuals(n, Z, R[mid], q=q[mid], t=t[mid], F=F[mid], M=M[mid])
    for key, v in res.items():
        assert np.max(np.abs(v)) < 3e-12, key  # measured <= 3.2e-13 (R, M), F exactly 0
    # and the whole second half is the mirror image of the first
    sm, mir = mirror_half_rod(
        n,
        Z,
        L,
        s[: mid + 1],
        {"R": R[: mid + 1], "t": t[: mid + 1], "M": M[: mid + 1], "q": q[: mid + 1]},
    )
    for key, full in (("R", R), ("t", t), ("M", M), ("q", q)):
        # integration from the apex: measured <= 5.2e-11
        assert np.max(np.abs(mir[key] - full[mid:][::-1])) < 5e-10, key
    # a wrong n (n + 1: axis -a) violates the quaternion conditions
    bad = midpoint_residuals(n + 1, Z, R[mid], q=q[mid])
    assert np.max(np.abs(bad["q"])) > 1e-2


def test_mirror_quaternion_matches_products():
    """The written-out mirror map of ``q`` equals ``-q_a q i`` by :func:`qmul`, and the fast
    numeric frames equal the generic formula."""
    from rodcont.rod.model import directors, directors_np

    rng = np.random.default_rng(3)
    q = rng.normal(size=(7, 4))
    for n in (0.3, 1.7, -2.2):
        _, mir = mirror_half_rod(n, 0.8, 1.0, np.linspace(0, 0.5, 7), {"q": q})
        qa = np.concatenate([[0.0], symmetry_axis(n)])
        # |q| <= 2.8: measured <= 2.2e-16 (was atol 1e-15 under the default rtol 1e-5)
        np.testing.assert_allclose(
            mir["q"], -qmul(qmul(qa, q), [0.0, 1.0, 0.0, 0.0]), rtol=0, atol=3e-15
        )
    d1, d2, d3 = directors(*q.T)
    # entries <= 11.6 (q not normalised): measured 1.8e-15
    np.testing.assert_allclose(
        directors_np(q), np.stack([np.stack(d, -1) for d in (d1, d2, d3)], -1), rtol=0, atol=2e-14
    )
