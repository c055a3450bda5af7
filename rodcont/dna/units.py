"""Units, constants and the supercoiling-density conversions.

Conventions (those of Neukirch's paper): forces in pN, lengths in nm, energies in
pN nm.  The bending rigidity is ``K0 = A kT`` (pN nm^2) with ``A`` the persistence
length, the relative extension is ``z = Z / L`` and the supercoiling density is
``sigma = Delta Lk / Lk0`` with ``Lk0 = L / H`` and ``Delta Lk = n`` (the number of
magnet turns).
"""

from __future__ import annotations

import numpy as np

from .errors import DNAError

__all__ = [
    "BOLTZMANN_PN_NM_PER_K",
    "RISE_NM_PER_BP",
    "HELICAL_REPEAT_BP",
    "kT_from_temperature",
    "contour_length_nm",
    "helical_pitch_nm",
    "linking_number_relaxed",
    "sigma_from_turns",
    "turns_from_sigma",
]

#: Boltzmann constant in pN nm / K (exact SI value 1.380649e-23 J/K).
BOLTZMANN_PN_NM_PER_K: float = 1.380649e-2
#: Rise per base pair of B-DNA used by the paper (nm).
RISE_NM_PER_BP: float = 0.34
#: Helical repeat of B-DNA used by the paper (bp per turn).
HELICAL_REPEAT_BP: float = 10.5


def kT_from_temperature(temperature_K: float) -> float:
    """Thermal energy ``k_B T`` in pN nm.

    Parameters
    ----------
    temperature_K : float
        Absolute temperature in kelvin (must be positive).

    Returns
    -------
    float
        ``k_B T`` in pN nm (4.114 pN nm at 298.15 K).
    """
    t = float(temperature_K)
    if not np.isfinite(t) or t <= 0.0:
        raise DNAError(f"temperature must be a positive number of kelvin, got {temperature_K!r}")
    return BOLTZMANN_PN_NM_PER_K * t


def contour_length_nm(
    *,
    length_nm: float | None = None,
    basepairs: float | None = None,
    rise_nm: float = RISE_NM_PER_BP,
) -> float:
    """Contour length ``L`` from nanometres or from a number of base pairs.

    Exactly one of ``length_nm`` and ``basepairs`` must be given; ``L = N * rise_nm``.
    """
    if (length_nm is None) == (basepairs is None):
        raise DNAError("give exactly one of the contour length (nm) and the number of base pairs")
    if length_nm is not None:
        value, what = float(length_nm), "contour length"
    else:
        value, what = float(basepairs) * float(rise_nm), "basepairs x rise"
        if not np.isfinite(rise_nm) or rise_nm <= 0:
            raise DNAError(f"rise per base pair must be positive, got {rise_nm!r}")
    if not np.isfinite(value) or value <= 0.0:
        raise DNAError(f"{what} must be positive, got {value!r}")
    return value


def helical_pitch_nm(
    repeat_bp: float = HELICAL_REPEAT_BP, rise_nm: float = RISE_NM_PER_BP
) -> float:
    """Helical pitch ``H = h * delta_z`` of the double helix (3.57 nm by default)."""
    h = float(repeat_bp) * float(rise_nm)
    if not np.isfinite(h) or h <= 0:
        raise DNAError(f"helical pitch must be positive, got {h!r}")
    return h


def linking_number_relaxed(length_nm: float, pitch_nm: float) -> float:
    """Relaxed linking number ``Lk0 = L / H``."""
    return float(length_nm) / float(pitch_nm)


def sigma_from_turns(turns, length_nm: float, pitch_nm: float):
    """Supercoiling density ``sigma = n / Lk0 = n H / L`` (array or scalar)."""
    return np.asarray(turns, dtype=float) / linking_number_relaxed(length_nm, pitch_nm)


def turns_from_sigma(sigma, length_nm: float, pitch_nm: float):
    """Inverse of :func:`sigma_from_turns`: ``n = sigma L / H``."""
    return np.asarray(sigma, dtype=float) * linking_number_relaxed(length_nm, pitch_nm)
