r"""The localized helix (homoclinic "localizing buckle") of the infinite twisted rod under tension.

Isotropic Kirchhoff rod, tension ``f`` along ``e_z`` (internal force ``F = f e_z``), axial moment
``M`` (``M.t = M.e_z = M``: the straight state at infinity).  Length unit ``lambda = sqrt(K0/f)``,
``x = s / lambda``, ``m = M / sqrt(K0 f) in (0, 2)``, ``b = sqrt(1 - m^2/4)``.  With ``theta`` the
tangent's angle to ``e_z`` and ``phi`` its azimuth (heavy-top / Kirchhoff kinetic analogy):

* ``M.e_z`` conserved: ``phi_x = m / (1 + cos theta)``;
* ``H = K0 kappa^2 / 2 + F.t = f`` (value at infinity):
  ``theta_x^2 = (1 - cos theta) (2 (1 + cos theta) - m^2) / (1 + cos theta)``;
* homoclinic solution (apex at ``x = 0``):

  .. math:: 1 - \cos\theta = 2 b^2 \operatorname{sech}^2(b x), \qquad
            \phi = m x / 2 + \arctan\!\big((2b/m) \tanh(b x)\big);

* position (from ``M + R x F = M e_z``, tails on the ``z`` axis):
  ``x + i y = lambda e^{i phi} (theta_x - i m sin(theta) / (1 + cos theta))`` (distance from the
  axis ``2 b lambda sech(b x)``), ``z = lambda (x - 2 b tanh(b x))``;
* end-shortening ``Delta Z = int (1 - cos theta) ds = 4 b lambda = 4 sqrt(1 - m^2/4) sqrt(K0/f)``;
* writhe (Fuller relative to ``e_z``, valid because ``1 + cos theta >= m^2/2 > 0``):
  ``Wr = (1/2pi) int (1 - cos theta) phi_s ds = (2/pi) arccos(m/2)``.

On a rod of length ``L >> lambda`` carrying one such buckle, ``n = Tw + Wr`` with
``Tw = M L / (2 pi K3)`` and ``Z / L = 1 - Delta Z / L``: :func:`localized_response`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "apex_angle",
    "end_shortening",
    "localized_cos_theta",
    "localized_frame_angles",
    "localized_position",
    "localized_response",
    "localized_tangent",
    "localized_writhe",
]


def _check_m(m: np.ndarray | float) -> np.ndarray:
    m = np.asarray(m, dtype=float)
    if np.any((m <= 0) | (m >= 2)):
        raise ValueError("the localized helix exists for 0 < m = M / sqrt(K0 f) < 2")
    return m


def _b(m: np.ndarray) -> np.ndarray:
    return np.sqrt(1.0 - 0.25 * m * m)


def localized_cos_theta(x: np.ndarray, m: float) -> np.ndarray:
    """``cos theta(x) = 1 - 2 (1 - m^2/4) sech^2(sqrt(1 - m^2/4) x)``, ``x = s sqrt(f/K0)``.

    Parameters
    ----------
    x : array_like
        Scaled arc length from the apex.
    m : float
        ``M / sqrt(K0 f)`` in ``(0, 2)``.

    Returns
    -------
    numpy.ndarray
        Cosine of the tangent's angle to the axis.
    """
    m = float(_check_m(m))
    b = _b(m)
    return 1.0 - 2.0 * b * b / np.cosh(b * np.asarray(x, dtype=float)) ** 2


def apex_angle(m: float) -> float:
    """Largest tangent angle, ``cos theta_max = m^2/2 - 1`` (``theta_max -> pi`` as ``m -> 0``)."""
    m = float(_check_m(m))
    return float(np.arccos(0.5 * m * m - 1.0))


def localized_frame_angles(x: np.ndarray, m: float) -> dict[str, np.ndarray]:
    """Closed-form angles of the tangent and their derivatives along the localized helix.

    Parameters
    ----------
    x : array_like
        Scaled arc length ``s sqrt(f/K0)`` from the apex.
    m : float
        ``M / sqrt(K0 f)``.

    Returns
    -------
    dict
        ``cos``, ``sin`` (of theta), ``theta_x``, ``phi``, ``phi_x``.
    """
    m = float(_check_m(m))
    b = float(_b(m))
    x = np.asarray(x, dtype=float)
    sech = 1.0 / np.cosh(b * x)
    th = np.tanh(b * x)
    g = np.sqrt(1.0 - b * b * sech * sech)  # = sqrt((1 + cos theta)/2)
    cos = 1.0 - 2.0 * b * b * sech * sech
    sin = 2.0 * b * sech * g
    theta_x = -2.0 * b * b * sech * th / g
    phi = 0.5 * m * x + np.arctan((2.0 * b / m) * th)
    phi_x = m / (1.0 + cos)
    return {"cos": cos, "sin": sin, "theta_x": theta_x, "phi": phi, "phi_x": phi_x}


def localized_tangent(x: np.ndarray, m: float) -> np.ndarray:
    """Unit tangent ``t(x)`` of the localized helix, shape ``(len(x), 3)``."""
    a = localized_frame_angles(x, m)
    return np.stack([a["sin"] * np.cos(a["phi"]), a["sin"] * np.sin(a["phi"]), a["cos"]], axis=-1)


def localized_position(x: np.ndarray, m: float) -> np.ndarray:
    """Centreline ``R(x)`` in units of ``sqrt(K0/f)``, apex at height 0, tails on the ``z`` axis.

    Parameters
    ----------
    x : array_like
        Scaled arc length from the apex.
    m : float
        ``M / sqrt(K0 f)``.

    Returns
    -------
    numpy.ndarray
        ``(len(x), 3)`` positions: ``x + i y = e^{i phi} (theta_x - i m sin/(1 + cos))``,
        ``z = x - 2 b tanh(b x)``.
    """
    a = localized_frame_angles(x, m)
    b = float(_b(float(m)))
    w = np.exp(1j * a["phi"]) * (a["theta_x"] - 1j * m * a["sin"] / (1.0 + a["cos"]))
    z = np.asarray(x, dtype=float) - 2.0 * b * np.tanh(b * np.asarray(x, dtype=float))
    return np.stack([w.real, w.imag, z], axis=-1)


def end_shortening(m: np.ndarray | float) -> np.ndarray:
    """``Delta Z sqrt(f/K0) = 4 sqrt(1 - m^2/4)`` (``4`` for the planar loop ``m -> 0``)."""
    m = _check_m(m)
    return 4.0 * _b(m)


def localized_writhe(m: np.ndarray | float) -> np.ndarray:
    """Writhe of the localized helix, ``(2/pi) arccos(m/2)`` (1 at ``m -> 0``, 0 at ``m = 2``)."""
    m = _check_m(m)
    return 2.0 / np.pi * np.arccos(0.5 * m)


def localized_response(
    m: np.ndarray | float, F: float, K3_over_K0: float
) -> tuple[np.ndarray, np.ndarray]:
    """Asymptotic extension--rotation curve of a long clamped rod carrying one localized buckle.

    Parameters
    ----------
    m : array_like
        ``M / sqrt(K0 f)`` in ``(0, 2)`` (the curve parameter; ``m -> 2`` is the straight rod's
        infinite-length buckling point).
    F : float
        ``f L^2 / K0`` (``>> 1`` for the asymptotics to apply; corrections are ``O(exp(-b sqrt F))``
        from the finite length plus the boundary layers at the clamps).
    K3_over_K0 : float
        Twist-to-bending stiffness ratio.

    Returns
    -------
    n, z : numpy.ndarray
        Turns ``n = m sqrt(F) / (2 pi K3/K0) + (2/pi) arccos(m/2)`` and extension
        ``z = Z/L = 1 - 4 sqrt(1 - m^2/4) / sqrt(F)``.
    """
    m = _check_m(m)
    sF = np.sqrt(float(F))
    n = m * sF / (2.0 * np.pi * K3_over_K0) + localized_writhe(m)
    z = 1.0 - end_shortening(m) / sF
    return n, z
