r"""The uniform 2-ply (plectoneme ply) of an isotropic Kirchhoff rod with frictionless self-contact.

Each strand is a helix of radius ``rho`` (strand axis distance = cross-section radius, so partners
are ``2 rho`` apart) and angle ``theta`` to the ply axis ``e_z'``; ``eps = +1`` for a right-handed
ply (azimuth increasing along the axis), ``-1`` for left-handed (the paper's chirality).  With
``sigma = eps sin(theta)``, ``omega = sigma / rho`` (azimuthal rate), ``kappa = sin^2(theta)/rho``:

* loop-part balance (force and moment of the rod beyond a cut through the ply) and the symmetry
  ``s -> L - s`` give ``F = F_phi e_phi`` (no force along the ply axis) and
  ``M.e_z' = -rho F_phi``; with ``M' + t x F = 0`` this yields
  ``K3 tau = -eps 2 K0 sin^3(theta) cos(theta) / (rho cos 2theta)
  = -eps K0 / (2 rho) (tan 2theta - sin 2theta)`` (the paper's eq. "twist ply", confirmed),
  ``F_phi = eps K0 sin^3(theta) / (rho^2 cos 2theta)``, contact pressure
  ``P = K0 sin^4(theta) / (rho^3 cos 2theta) >= 0``;
* the Kirchhoff Hamiltonian ``H = K0 kappa^2/2 + K3 tau^2/2 + F.t`` is conserved through
  frictionless contact, so ``H(ply) = H(straight tail) = K3 tau^2/2 + f``:

  .. math:: \frac{f \rho^2}{K_0} = \sin^4\theta \left(\frac12 + \frac{1}{\cos 2\theta}\right)
            = \tfrac32 \theta^4 + \theta^6 + O(\theta^8),

  independent of ``K3/K0``.  The paper's fit is ``phi_3 = 1.65805 theta^4``.
* ply writhe ``Wr = -eps L_ply sin(2 theta) / (4 pi rho)`` (``L_ply``: total strand length).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "PAPER_FIT_COEFFICIENT",
    "paper_fit",
    "ply_force",
    "ply_state",
    "ply_theta",
    "ply_twist_rate",
    "ply_writhe",
    "ply_strand",
]

PAPER_FIT_COEFFICIENT = 1.65805


def ply_force(theta: np.ndarray | float) -> np.ndarray:
    """Dimensionless tension ``phi(theta) = f rho^2 / K0`` of the uniform ply (closed form).

    Parameters
    ----------
    theta : array_like
        Ply angle in ``(0, pi/4)`` (the contact pressure is positive only there).

    Returns
    -------
    numpy.ndarray
        ``sin^4(theta) (1/2 + 1/cos(2 theta))``.
    """
    th = np.asarray(theta, dtype=float)
    if np.any((th <= 0) | (th >= np.pi / 4)):
        raise ValueError("the uniform ply exists for 0 < theta < pi/4")
    return np.sin(th) ** 4 * (0.5 + 1.0 / np.cos(2.0 * th))


def paper_fit(theta: np.ndarray | float) -> np.ndarray:
    """The paper's fit ``phi_3(theta) = 1.65805 theta^4``."""
    return PAPER_FIT_COEFFICIENT * np.asarray(theta, dtype=float) ** 4


def ply_theta(f: float, K0: float, rho: float) -> float:
    """Invert :func:`ply_force`: the ply angle selected by tension ``f`` and radius ``rho``.

    Parameters
    ----------
    f, K0, rho : float
        Tension, bending stiffness, cross-section (contact) radius.

    Returns
    -------
    float
        ``theta`` in ``(0, pi/4)`` (``ply_force`` is increasing from 0 to infinity there).
    """
    target = f * rho * rho / K0
    if target <= 0:
        raise ValueError("f rho^2 / K0 must be positive")
    hi = np.pi / 4 * (1 - 1e-15)
    return float(
        brentq(
            lambda th: float(ply_force(th)) - target,
            1e-8,
            hi,
            xtol=1e-15,
            rtol=4 * np.finfo(float).eps,
        )
    )


def ply_twist_rate(theta: float, rho: float, K0: float, K3: float, eps: int) -> float:
    """Twist rate in the ply, ``tau = -eps K0 / (2 rho K3) (tan 2theta - sin 2theta)``.

    Parameters
    ----------
    theta, rho : float
        Ply angle and radius.
    K0, K3 : float
        Bending and twist stiffness.
    eps : {+1, -1}
        Chirality (``+1`` right-handed).

    Returns
    -------
    float
        ``tau`` (the same along the whole rod, tails included).
    """
    return -eps * K0 / (2.0 * rho * K3) * (np.tan(2 * theta) - np.sin(2 * theta))


def ply_writhe(L_ply: float, theta: float, rho: float, eps: int) -> float:
    """Writhe of a ply of total strand length ``L_ply``: ``-eps L_ply sin(2theta) / (4 pi rho)``."""
    return -eps * L_ply * np.sin(2 * theta) / (4.0 * np.pi * rho)


def ply_state(theta: float, rho: float, K0: float, K3: float, eps: int) -> dict[str, float]:
    """Mechanical state of a strand of the uniform ply (cylindrical frame of the strand point).

    Parameters
    ----------
    theta, rho, K0, K3 : float
        Ply angle, radius, bending and twist stiffness.
    eps : {+1, -1}
        Chirality.

    Returns
    -------
    dict
        ``kappa`` (curvature), ``omega`` (azimuthal rate), ``M3`` (``K3 tau``), ``M_phi``, ``M_z``
        (moment components), ``F_phi`` (force; ``F_r = F_z = 0``), ``P`` (contact pressure per unit
        length, outward), ``f`` (tail tension from conservation of ``H``), ``H``.
    """
    sig = eps * np.sin(theta)
    c = np.cos(theta)
    om = sig / rho
    c2 = np.cos(2 * theta)
    M3 = -2.0 * K0 * sig**2 * c * om / c2
    F_phi = K0 * sig * om**2 / c2
    kappa = sig * sig / rho
    H = 0.5 * K0 * kappa**2 + 0.5 * M3**2 / K3 + sig * F_phi
    return {
        "kappa": kappa,
        "omega": om,
        "M3": M3,
        "M_phi": sig * (M3 - K0 * c * om),
        "M_z": K0 * sig**2 * om + M3 * c,
        "F_phi": F_phi,
        "P": om * F_phi,
        "f": H - 0.5 * M3**2 / K3,
        "H": H,
    }


def ply_strand(s: np.ndarray, theta: float, rho: float, eps: int, strand: int = 0) -> np.ndarray:
    """Centreline of one strand, ``R = (rho cos psi, rho sin psi, s cos theta)``, ``psi = omega s``.

    Parameters
    ----------
    s : array_like
        Arc length along the strand.
    theta, rho : float
        Ply angle and radius.
    eps : {+1, -1}
        Chirality.
    strand : {0, 1}
        Strand 1 is strand 0 rotated by pi about the ply axis (same ``s`` = same height).

    Returns
    -------
    numpy.ndarray
        ``(len(s), 3)`` positions.
    """
    s = np.asarray(s, dtype=float)
    psi = eps * np.sin(theta) / rho * s + np.pi * strand
    return np.stack([rho * np.cos(psi), rho * np.sin(psi), s * np.cos(theta)], axis=-1)
