r"""Linear stability of the straight, clamped--clamped, twisted rod under tension.

Small transverse deflection ``w = x + i y`` of the straight rod along ``e_z`` (bending stiffness
``K0``, axial moment ``M = K3 tau``, tension ``f``) obeys

.. math::  K_0 w'''' - i M w''' - f w'' = 0, \qquad w = w' = 0 \ \text{at}\ s = 0, L.

With ``u = w'`` this integrates once to ``K0 u'' - i M u' - f u = c`` and the clamped conditions
become ``u(0) = u(L) = 0`` and ``\int_0^L u ds = 0``.  The exponents are ``i k_{1,2}`` with
``k_{1,2} = (M \pm \sqrt{M^2 - 4 K_0 f}) / (2 K_0)``.  Writing ``a_j = k_j L / 2`` the 3x3
characteristic determinant equals (see ``docs/rod_theory.md``)

.. math::  D = 2 i L\, e^{i(a_1 + a_2)}\, a_1^2 a_2^2 (a_1 - a_2)\, \Phi(a_1, a_2),
           \qquad \Phi = \frac{a_2 S(a_1) C(a_2) - a_1 S(a_2) C(a_1)}{a_1 - a_2},

with ``S(x) = sin x / x`` and ``C(x) = (sin x - x cos x) / x^3`` (both entire and even).  The
prefactors are where the raw determinant has its spurious zeros: ``a_1 = a_2`` (coalescing
exponents, ``M = 2 sqrt(K0 f)``) and ``a_2 = 0`` (``f = 0``, where the exponential ansatz loses a
solution; the raw determinant then vanishes identically in ``M``).  ``Phi`` is real for
``M > 2 sqrt(K0 f)`` and has no zero for ``M < 2 sqrt(K0 f)`` (complex-conjugate exponents, proof in
the doc), so the critical moment is the first zero of the real function ``Phi`` on the branch
``M > 2 sqrt(K0 f)``.  It is located by scanning ``q = (a_1 - a_2) / 2`` on a fine grid (the zeros
are separated by about pi/2 in ``q``) and refining the first sign change with Brent's method.

``critical_moment_spectral`` is an independent check: a Chebyshev collocation discretisation of the
linear eigenproblem solved with a dense generalised eigenvalue solver.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg
from scipy.optimize import brentq

__all__ = [
    "characteristic_function",
    "critical_moment",
    "critical_moment_dimensionless",
    "critical_moment_spectral",
    "critical_turns",
    "greenhill_clamped",
]


def _sinc(x: np.ndarray | float) -> np.ndarray:
    """Return ``sin(x)/x`` (entire)."""
    return np.sinc(np.asarray(x, dtype=float) / np.pi)


def _cfun(x: np.ndarray | float) -> np.ndarray:
    """Return ``(sin x - x cos x) / x^3`` (entire, ``1/3`` at 0), stable for small ``x``."""
    x = np.asarray(x, dtype=float)
    out = np.empty_like(x)
    small = np.abs(x) < 1e-2
    xs = x[small]
    x2 = xs * xs
    # series: 1/3 - x^2/30 + x^4/840 - x^6/45360
    out[small] = 1.0 / 3.0 - x2 / 30.0 + x2 * x2 / 840.0 - x2 * x2 * x2 / 45360.0
    xl = x[~small]
    out[~small] = (np.sin(xl) - xl * np.cos(xl)) / xl**3
    return out


def characteristic_function(q: np.ndarray | float, F: float) -> np.ndarray:
    """Normalised characteristic function ``Phi`` of the clamped twisted rod.

    Parameters
    ----------
    q : array_like
        ``q = (a_1 - a_2)/2 = L sqrt(M^2 - 4 K0 f) / (4 K0) > 0``.
    F : float
        Dimensionless tension ``f L^2 / K0 >= 0``.

    Returns
    -------
    numpy.ndarray
        ``Phi(a_1, a_2)`` with ``a_{1,2} = p +- q`` and ``p = sqrt(q^2 + F/4)``.  Its zeros are the
        buckling moments ``M L / K0 = 4 p``; it is negative for small ``q``.
    """
    q = np.asarray(q, dtype=float)
    if F < 0:
        raise ValueError("tension must be non-negative (compression is a different problem)")
    p = np.sqrt(q * q + 0.25 * F)
    a1 = p + q
    a2 = 0.25 * F / a1  # = p - q without cancellation
    num = a2 * _sinc(a1) * _cfun(a2) - a1 * _sinc(a2) * _cfun(a1)
    return num / (2.0 * q)


def critical_moment_dimensionless(F: float, *, dq: float = 0.01, q_max: float = 50.0) -> float:
    """First buckling moment ``mu = M_c L / K0`` of the clamped twisted rod.

    Parameters
    ----------
    F : float
        Dimensionless tension ``f L^2 / K0 >= 0``.
    dq : float, optional
        Scan step in ``q``.  Consecutive zeros are about pi/2 apart, so 0.01 cannot skip one.
    q_max : float, optional
        Upper end of the scan (never reached in practice: the first zero lies in ``(pi/2, 2.25)``).

    Returns
    -------
    float
        ``M_c L / K0``; equals ``2 x_1 = 8.98682`` (``tan x_1 = x_1``) at ``F = 0`` and tends to
        ``2 sqrt(F)`` (``M_c = 2 sqrt(K0 f)``) for ``F -> infinity``.
    """
    F = float(F)
    qs = np.arange(dq, q_max + dq, dq)
    vals = characteristic_function(qs, F)
    sign_change = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) <= 0)[0]
    if sign_change.size == 0:
        raise RuntimeError(f"no buckling moment found for F = {F}")
    i = sign_change[0]
    if vals[i] == 0.0:
        qc = qs[i]
    else:
        qc = brentq(
            lambda q: float(characteristic_function(q, F)),
            qs[i],
            qs[i + 1],
            xtol=1e-15,
            rtol=4 * np.finfo(float).eps,
            maxiter=200,
        )
    return float(2.0 * np.sqrt(4.0 * qc * qc + F))


def critical_moment(f: float, K0: float, L: float) -> float:
    """Critical axial moment ``M_c`` of the clamped rod of length ``L`` under tension ``f``.

    Parameters
    ----------
    f : float
        Tension (force units), ``f >= 0``.
    K0 : float
        Bending stiffness.
    L : float
        Length.

    Returns
    -------
    float
        ``M_c = (K0 / L) mu(f L^2 / K0)``, the smallest ``|M|`` at which the straight rod has a
        non-trivial neutral mode (the first branch point on the straight branch).
    """
    return K0 / L * critical_moment_dimensionless(f * L * L / K0)


def critical_turns(f: float, K0: float, K3: float, L: float) -> float:
    """Critical clamp turns ``n_c = M_c L / (2 pi K3)`` (straight rod: ``tau = 2 pi n / L``).

    Parameters
    ----------
    f, K0, L : float
        As in :func:`critical_moment`.
    K3 : float
        Twist stiffness.

    Returns
    -------
    float
        Turns at the first branch point of the straight branch.
    """
    return critical_moment(f, K0, L) * L / (2.0 * np.pi * K3)


def greenhill_clamped() -> float:
    """Return ``M L / K0`` of the untensioned clamped rod, ``2 x_1`` with ``tan x_1 = x_1``.

    Returns
    -------
    float
        ``8.986818916...``, computed by root finding on ``sin x - x cos x`` in ``(pi, 3 pi / 2)``.
    """
    x1 = brentq(lambda x: np.sin(x) - x * np.cos(x), np.pi + 0.1, 1.5 * np.pi - 1e-9, xtol=1e-15)
    return 2.0 * x1


def _cheb(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev--Gauss--Lobatto points on [-1, 1] and the differentiation matrix (Trefethen)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.ones(N + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    D -= np.diag(D.sum(axis=1))
    return x, D


def _clenshaw_curtis(N: int) -> np.ndarray:
    """Clenshaw--Curtis weights on the Chebyshev--Lobatto points of :func:`_cheb`."""
    theta = np.pi * np.arange(N + 1) / N
    w = np.zeros(N + 1)
    v = np.ones(N - 1)
    if N % 2 == 0:
        w[0] = w[N] = 1.0 / (N * N - 1)
        for k in range(1, N // 2):
            v -= 2.0 * np.cos(2 * k * theta[1:-1]) / (4 * k * k - 1)
        v -= np.cos(N * theta[1:-1]) / (N * N - 1)
    else:
        w[0] = w[N] = 1.0 / (N * N)
        for k in range(1, (N - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * k * theta[1:-1]) / (4 * k * k - 1)
    w[1:-1] = 2.0 * v / N
    return w


def critical_moment_spectral(F: float, N: int = 64) -> float:
    """Independent check: ``M_c L / K0`` from a Chebyshev collocation eigenproblem.

    Discretises ``u'' - i mu u' - F u = c`` on ``[0, 1]`` (``u = w'``, ``K0 = L = 1``) with
    ``u(0) = u(1) = 0`` and ``int u = 0`` (Clenshaw--Curtis), unknowns ``(u_j, c)``, as the
    generalised eigenproblem ``A x = mu B x`` and returns the smallest positive finite real ``mu``.

    Parameters
    ----------
    F : float
        ``f L^2 / K0``.
    N : int, optional
        Polynomial degree.  ``N = 64`` gives ~1e-10 for ``F <= 1000``.

    Returns
    -------
    float
        The critical ``M L / K0``.
    """
    x, D = _cheb(N)
    D1 = 2.0 * D  # map [-1, 1] -> [0, 1]
    D2 = D1 @ D1
    w = 0.5 * _clenshaw_curtis(N)
    n = N + 2
    A = np.zeros((n, n), dtype=complex)
    B = np.zeros((n, n), dtype=complex)
    A[1:N, : N + 1] = D2[1:N] - F * np.eye(N + 1)[1:N]
    A[1:N, N + 1] = -1.0
    B[1:N, : N + 1] = 1j * D1[1:N]
    A[0, 0] = 1.0
    A[N, N] = 1.0
    A[N + 1, : N + 1] = w
    ev = linalg.eigvals(A, B)
    ev = ev[np.isfinite(ev)]
    good = ev[(np.abs(ev.imag) < 1e-6 * np.maximum(1.0, np.abs(ev.real))) & (ev.real > 0)]
    if good.size == 0:
        raise RuntimeError("no real positive eigenvalue found")
    return float(np.min(good.real))
