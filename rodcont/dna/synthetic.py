"""Synthetic magnetic-tweezer response curves (the generator behind scripts/synthetic_curves.py).

For each force the curve is built from the paper's model:

* plateau ``z = z(0)`` from the worm-like chain (Marko-Siggia by default);
* linear plectonemic regime, eq. (15):
  ``z = z_beta + alpha sigma`` with ``z_beta = z0 (1 + (K0/K3)(1/cos 2theta - 1))`` and
  ``alpha = -4 pi rho z0 / (H sin 2theta)``;
* between them a C2-smooth transition of half-width ``w`` (in sigma) centred on the
  buckling point ``sigma_b`` where the line meets the plateau:
  ``z = z0 + alpha w g((sigma - sigma_b)/w)``, ``g(x) = (x+1)^3 (3-x)/16`` on [-1, 1],
  ``g = 0`` below and ``g = x`` above, so the curve is *exactly* the line beyond
  ``sigma_b + w`` (the noise-free round trip is then exact).

Negative turns are mirrored (the low-force symmetric case), held at the plateau, or
omitted.  Gaussian noise (in nm, seeded) is optional.
"""

from __future__ import annotations

import csv
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DNAError
from .ply import Phi3, load_phi3, rho_from_theta
from .units import helical_pitch_nm, linking_number_relaxed
from .wlc import z_wlc

__all__ = [
    "CurveSpec",
    "SyntheticCurve",
    "transition_profile",
    "model_curve",
    "generate_curves",
    "write_response_csv",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CurveSpec:
    """Parameters of one synthetic curve.

    ``rho_nm=None`` takes rho from the ply relation ``rho = sqrt(K0 phi3(theta)/f)``, which
    makes the curve exactly consistent with the extraction.
    """

    force_pN: float
    theta_rad: float
    K3_over_K0: float
    rho_nm: float | None = None


@dataclass(frozen=True)
class SyntheticCurve:
    """One generated curve with its true parameters."""

    force_pN: float
    theta_rad: float
    rho_nm: float
    K3_over_K0: float
    z0: float
    slope: float
    intercept: float
    sigma_buckle: float
    turns: np.ndarray
    extension_nm: np.ndarray


def transition_profile(x):
    """C2 smooth ramp: 0 for x <= -1, x for x >= 1, ``(x+1)^3 (3-x)/16`` between."""
    x = np.asarray(x, dtype=float)
    mid = (x + 1.0) ** 3 * (3.0 - x) / 16.0
    return np.where(x <= -1.0, 0.0, np.where(x >= 1.0, x, mid))


def model_curve(sigma, z0: float, slope: float, intercept: float, width: float):
    """Plateau-transition-line profile ``z(sigma)`` for ``sigma >= 0`` (see module doc)."""
    sb = (intercept - z0) / (-slope)
    return z0 + slope * width * transition_profile((np.asarray(sigma) - sb) / width)


def generate_curves(
    specs,
    *,
    A_nm: float,
    kT: float,
    length_nm: float,
    pitch_nm: float | None = None,
    phi3: Phi3 | None = None,
    wlc_model: str = "marko-siggia",
    n_points: int = 61,
    z_end_fraction: float = 0.15,
    transition_fraction: float = 0.3,
    negative_side: str = "mirror",
    noise_nm: float = 0.0,
    seed: int | None = None,
    turn_step: float | None = None,
    consistency_tol: float = 1e-3,
) -> list[SyntheticCurve]:
    """Generate one response curve per :class:`CurveSpec`.

    Parameters
    ----------
    specs : iterable of CurveSpec
        Force, ply angle, radius and stiffness ratio of each curve.
    A_nm, kT, length_nm : float
        Persistence length (nm), thermal energy (pN nm), contour length (nm).
    pitch_nm : float, optional
        Helical pitch H (default 10.5 x 0.34 nm).
    phi3 : Phi3, optional
        Ply relation used when ``rho_nm`` is None and for the consistency check.
    wlc_model : str
        Model of ``z(0)``.
    n_points : int
        Points on the positive side, evenly spaced from 0 to the turn where the line
        reaches ``z_end_fraction * z0`` (ignored when ``turn_step`` is given).
    transition_fraction : float
        Transition half-width as a fraction of the buckling density ``sigma_b``.
    negative_side : {"mirror", "plateau", "none"}
        What to emit at negative turns.
    noise_nm : float
        Standard deviation of the Gaussian noise on the extension.
    seed : int, optional
        Seed of the noise generator.
    turn_step : float, optional
        Fixed spacing of the turns instead of ``n_points``.
    consistency_tol : float
        A warning is logged when a given ``rho_nm`` differs from the ply relation by
        more than this relative amount.

    Returns
    -------
    list of SyntheticCurve
    """
    H = helical_pitch_nm() if pitch_nm is None else float(pitch_nm)
    phi = load_phi3(phi3)
    if negative_side not in ("mirror", "plateau", "none"):
        raise DNAError(f"negative_side must be mirror, plateau or none, got {negative_side!r}")
    if not (0 < z_end_fraction < 1):
        raise DNAError("z_end_fraction must lie in (0, 1)")
    if noise_nm < 0:
        raise DNAError("noise must be non-negative")
    lk0 = linking_number_relaxed(length_nm, H)
    K0 = A_nm * kT
    rng = np.random.default_rng(seed)
    out = []
    for spec in specs:
        f, th, k = float(spec.force_pN), float(spec.theta_rad), float(spec.K3_over_K0)
        if not (f > 0 and 0 < th < math.pi / 4 and k > 0):
            raise DNAError(f"bad curve parameters {spec}: need f > 0, 0 < theta < pi/4, K3/K0 > 0")
        rho_ply = float(rho_from_theta(th, f, K0, phi))
        rho = rho_ply if spec.rho_nm is None else float(spec.rho_nm)
        mismatch = rho / rho_ply - 1.0
        if abs(mismatch) > consistency_tol:
            log.warning(
                "f = %g pN: rho = %g nm differs from the ply relation (%g nm) by %.2g; "
                "the extraction will not return these inputs exactly",
                f,
                rho,
                rho_ply,
                mismatch,
            )
        z0 = float(z_wlc(f, A_nm, kT, wlc_model))
        slope = -4.0 * math.pi * rho * z0 / (H * math.sin(2 * th))
        intercept = z0 * (1.0 + (1.0 / k) * (1.0 / math.cos(2 * th) - 1.0))
        sb = (intercept - z0) / (-slope)
        width = transition_fraction * sb
        sig_end = (intercept - z_end_fraction * z0) / (-slope)
        n_end = sig_end * lk0
        if turn_step is None:
            n_pos = np.linspace(0.0, n_end, int(n_points))
        else:
            n_pos = np.arange(0.0, n_end + 1e-12, float(turn_step))
        z_pos = model_curve(n_pos / lk0, z0, slope, intercept, width)
        if negative_side == "mirror":
            n = np.concatenate([-n_pos[:0:-1], n_pos])
            zz = np.concatenate([z_pos[:0:-1], z_pos])
        elif negative_side == "plateau":
            n_neg = -n_pos[1:][n_pos[1:] <= 0.5 * n_end][::-1]
            n = np.concatenate([n_neg, n_pos])
            zz = np.concatenate([np.full(n_neg.size, z0), z_pos])
        else:
            n, zz = n_pos, z_pos
        ext = zz * length_nm
        if noise_nm > 0:
            ext = ext + rng.normal(0.0, noise_nm, size=ext.size)
        out.append(SyntheticCurve(f, th, rho, k, z0, slope, intercept, sb, n, ext))
    return out


def write_response_csv(curves, path: str | Path) -> Path:
    """Write curves in the input format ``force_pN,turns,extension_nm``."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["force_pN", "turns", "extension_nm"])
        for c in curves:
            for n, e in zip(c.turns, c.extension_nm, strict=True):
                w.writerow([repr(float(c.force_pN)), repr(float(n)), repr(float(e))])
    return path
