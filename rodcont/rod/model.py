r"""Kirchhoff rod equations: unit-quaternion frame, spatial moment, constant force.

Inextensible, unshearable rod, arc length ``s``. Its fields::

    R(s)             centreline (not collocated, see :data:`STATES`)
    q0, q1, q2, q3   unit quaternion of the material frame, d_i = q e_i q*  (d3 = t)
    Mx, My, Mz       internal moment M(s) in the fixed (spatial) basis

Equations (no distributed load, so the internal force ``F`` is constant and enters as
parameters)::

    R' = d3,   q' = ½ q ⊗ (0, u),   M' = F × d3,
    u = (m1/K1, m2/K2, m3/K3),  m_i = M·d_i         (body-frame moment, linear constitutive law)

with ``K1 = K0`` (the unit of stiffness), ``K2`` the second bending stiffness (``K0`` for a
circular section) and ``K3`` the twist stiffness. Gauss collocation preserves the quadratic
invariant ``|q|² `` exactly (``q' = ½ Ω(u) q`` with ``Ω`` skew), so no normalisation is imposed
and only three components of an end quaternion may be prescribed.

Invariants used as checks: ``|q| = 1``; ``H = ½ m·K⁻¹m + F·t`` constant along the rod (``F' = 0``,
no load); for ``K1 = K2``, ``M·t = K3 τ`` constant; ``M + R × F`` constant.

The planar rod (elastica) has states ``θ, m, x, y`` with ``θ' = m/K0``, ``m' = F_x sin θ −
F_y cos θ`` in the notation of :mod:`rodcont.problems.elastica` (compression ``P = −F_x``).

All symbolic helpers work for CasADi ``SX`` and for numpy arrays (they only use arithmetic).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

Expr = Any

STATES: tuple[str, ...] = ("q0", "q1", "q2", "q3", "Mx", "My", "Mz")
"""State names of the 3D rod, in segment order: the frame and the moment. The centreline is
not collocated (R' = d3 feeds no equation): the end on the z axis is the pair of integral
constraints ∫ d3·e_x = ∫ d3·e_y = 0 (:func:`rodcont.rod.boundary.end_on_axis`), which the
collocation's Gauss rule evaluates exactly as collocating x, y would, and
:func:`rodcont.rod.monitors.view` recovers R by the same quadrature (blocks of 28 rows at
NCOL = 4 instead of 36 with x, y collocated)."""

HALF_STATES: tuple[str, ...] = STATES
"""State names of the symmetric half rod: the same as :data:`STATES`; its one condition on R,
the midpoint on the symmetry axis, is the integral constraint ∫ d3·b ds = 0
(:func:`rodcont.rod.boundary.on_symmetry_axis`)."""

PLANAR_STATES: tuple[str, ...] = ("theta", "m", "x", "y")
"""State names of the planar rod (no frame, no twist)."""


# ------------------------------------------------------------------------------------------
# quaternion algebra (generic: CasADi SX or numpy)
def directors(q0: Expr, q1: Expr, q2: Expr, q3: Expr) -> tuple[list, list, list]:
    """Columns ``d1, d2, d3`` of the rotation matrix of ``q`` (homogeneous form).

    The homogeneous form equals ``|q|²`` times the rotation matrix; on the continuation it is
    the rotation matrix to rounding because ``|q| = 1`` is preserved.
    """
    a, b, c, d = q0 * q0, q1 * q1, q2 * q2, q3 * q3
    d1 = [a + b - c - d, 2 * (q1 * q2 + q0 * q3), 2 * (q1 * q3 - q0 * q2)]
    d2 = [2 * (q1 * q2 - q0 * q3), a - b + c - d, 2 * (q2 * q3 + q0 * q1)]
    d3 = [2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), a - b - c + d]
    return d1, d2, d3


def dot(u: Sequence, v: Sequence) -> Expr:
    """Euclidean product of two 3-lists."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def cross(u: Sequence, v: Sequence) -> list:
    """Cross product of two 3-lists."""
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def quat_rate(q: Sequence, u: Sequence) -> list:
    """``½ q ⊗ (0, u)``: derivative of the frame quaternion for body Darboux vector ``u``."""
    q0, q1, q2, q3 = q
    return [
        -0.5 * (q1 * u[0] + q2 * u[1] + q3 * u[2]),
        0.5 * (q0 * u[0] + q2 * u[2] - q3 * u[1]),
        0.5 * (q0 * u[1] + q3 * u[0] - q1 * u[2]),
        0.5 * (q0 * u[2] + q1 * u[1] - q2 * u[0]),
    ]


StiffnessFn = Callable[[Mapping[str, Expr]], tuple[Expr, Expr, Expr]]
ForceFn = Callable[[Mapping[str, Expr]], tuple[Expr, Expr, Expr]]


def rod_rhs(stiffness: StiffnessFn, force: ForceFn) -> Callable:
    """Right-hand side ``rhs(s, x, p)`` of the 3D Kirchhoff rod in :data:`STATES` order.

    Parameters
    ----------
    stiffness
        ``p -> (K1, K2, K3)`` (expressions of the parameters or numbers).
    force
        ``p -> (Fx, Fy, Fz)``: the constant internal force of this segment.

    Returns
    -------
    callable
        The rhs for :meth:`rodcont.bvp.BVP.add_segment`.
    """

    def rhs(s, x, p):
        q = [x["q0"], x["q1"], x["q2"], x["q3"]]
        M = [x["Mx"], x["My"], x["Mz"]]
        d1, d2, d3 = directors(*q)
        K1, K2, K3 = stiffness(p)
        u = [dot(M, d1) / K1, dot(M, d2) / K2, dot(M, d3) / K3]
        return [*quat_rate(q, u), *cross(force(p), d3)]

    return rhs


def tangent(x: Mapping[str, Expr]) -> list:
    """The tangent ``d3`` of the frame in the states ``x`` (the integrand of R)."""
    return directors(x["q0"], x["q1"], x["q2"], x["q3"])[2]


def planar_rhs(s, x, p):
    """Planar elastica ``θ' = m, m' = −P sin θ + Q cos θ, x' = cos θ, y' = sin θ`` (K0 = 1)."""
    import casadi as ca

    th = x["theta"]
    return [x["m"], -p["P"] * ca.sin(th) + p["Q"] * ca.cos(th), ca.cos(th), ca.sin(th)]


# ------------------------------------------------------------------------------------------
# numeric helpers
def directors_np(q: np.ndarray) -> np.ndarray:
    """Frames of an ``(N, 4)`` quaternion array as ``(N, 3, 3)`` (columns d1, d2, d3)."""
    q = np.asarray(q, float)
    # the homogeneous frame is a quadratic form in q: one product with the 16 q_k q_l beats
    # ~30 ufunc calls on columns (the rod monitors need frames at every continuation point)
    qq = (q[:, :, None] * q[:, None, :]).reshape(len(q), 16)
    return (qq @ _directors_form()).reshape(len(q), 3, 3)


@lru_cache(maxsize=1)
def _directors_form() -> np.ndarray:
    """``C`` with ``directors_np(q) = (q_k q_l)_{kl} @ C`` (``(16, 9)``), read off
    :func:`directors` by polarisation (its coefficients are 0, ±1, ±2: the halves are exact)."""

    def frame(x: np.ndarray) -> np.ndarray:
        return np.array(directors(*x), float).T.ravel()  # rows of [d1 d2 d3]

    E = np.eye(4)
    C = np.empty((4, 4, 9))
    for k in range(4):
        for m in range(4):
            C[k, m] = (
                0.5 * (frame(E[k] + E[m]) - frame(E[k]) - frame(E[m])) if k != m else frame(E[k])
            )
    return C.reshape(16, 9)


def body_moment(q: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Body components ``m_i = M·d_i`` (``(N, 3)``)."""
    D = directors_np(q)
    return (np.asarray(M, float)[:, None, :] @ D)[:, 0]


def straight_states(s: np.ndarray, turns: float, K3: float, length: float) -> np.ndarray:
    """The straight twisted rod: ``R = s e_z``, ``q = q_z(2π n s/L)``, ``M = K3 τ e_z``.

    Parameters
    ----------
    s
        Arc lengths.
    turns
        End rotation ``n`` (turns) over the length ``length``.
    K3
        Twist stiffness.
    length
        Rod length ``L`` (``τ = 2π n / L``).

    Returns
    -------
    numpy.ndarray
        ``(len(s), 10)``: R (3), q (4), M (3).
    """
    s = np.asarray(s, float)
    tau = 2 * np.pi * turns / length
    z = np.zeros_like(s)
    return np.column_stack(
        [z, z, s, np.cos(0.5 * tau * s), z, z, np.sin(0.5 * tau * s), z, z, z + K3 * tau]
    )
