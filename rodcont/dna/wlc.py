"""Worm-like-chain force-extension relations and the fit of the persistence length.

The paper's eq. (1) is printed as ``z(n=0) = 1 - (4 kT / (A f))^(1/2)``; that is wrong
(it gives a *negative* extension, about -0.145, at f = 0.25 pN with A = 50 nm and
kT = 4.1 pN nm).  The high-force asymptote of the worm-like chain is

    z = 1 - (kT / (4 A f))^(1/2)                       (:func:`z_asymptote`)

and the Marko-Siggia interpolation formula, exact at both low and high force and
within about 10 % in between, is

    f A / kT = z + 1 / (4 (1 - z)^2) - 1/4             (:func:`force_marko_siggia`).

Both have the same leading high-force behaviour; the printed formula is kept only as
:func:`z_paper_eq1_as_printed` to document the error.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .errors import DNAError

__all__ = [
    "WLC_MODELS",
    "z_asymptote",
    "z_paper_eq1_as_printed",
    "force_marko_siggia",
    "z_marko_siggia",
    "z_wlc",
    "dz_dA",
    "PersistenceFit",
    "fit_persistence_length",
]

log = logging.getLogger(__name__)

#: Names accepted by :func:`z_wlc` and :func:`fit_persistence_length`.
WLC_MODELS = ("marko-siggia", "asymptote")


def _check_positive(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise DNAError(f"{name} must be positive and finite, got {value!r}")
    return arr


def z_asymptote(force_pN, A_nm, kT):
    """High-force WLC asymptote ``z = 1 - sqrt(kT / (4 A f))``.

    Parameters
    ----------
    force_pN : float or array_like
        Pulling force (pN).
    A_nm : float
        Bending persistence length (nm).
    kT : float
        Thermal energy (pN nm).

    Returns
    -------
    float or ndarray
        Relative extension ``z = Z / L`` (can be negative at very low force, where the
        asymptote is meaningless).
    """
    f = _check_positive("force", force_pN)
    return 1.0 - np.sqrt(kT / (4.0 * A_nm * f))


def z_paper_eq1_as_printed(force_pN, A_nm, kT):
    """The paper's eq. (1) exactly as printed, ``1 - sqrt(4 kT / (A f))`` (WRONG).

    Kept only so that tests and docs can show the error: the factor 4 is on the
    wrong side of the fraction (it should be ``kT / (4 A f)``).
    """
    f = _check_positive("force", force_pN)
    return 1.0 - np.sqrt(4.0 * kT / (A_nm * f))


def force_marko_siggia(z, A_nm, kT):
    """Marko-Siggia interpolation: force (pN) at relative extension ``z`` in [0, 1)."""
    z = np.asarray(z, dtype=float)
    return (kT / A_nm) * (z + 0.25 / (1.0 - z) ** 2 - 0.25)


def z_marko_siggia(force_pN, A_nm, kT):
    """Relative extension from the Marko-Siggia formula (inverse of :func:`force_marko_siggia`).

    With ``u = 1 - z`` the relation is the cubic ``4 u^3 + (4 F - 3) u^2 - 1 = 0``,
    ``F = f A / kT``, which has exactly one root in (0, 1] for ``F >= 0``; it is found
    by vectorised bisection followed by Newton polishing.
    """
    f = _check_positive("force", force_pN)
    F = np.asarray(f * A_nm / kT, dtype=float)
    lo = np.zeros_like(F)
    hi = np.ones_like(F)

    def p(u):
        return 4.0 * u**3 + (4.0 * F - 3.0) * u**2 - 1.0

    for _ in range(60):
        mid = 0.5 * (lo + hi)
        neg = p(mid) < 0.0
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    u = 0.5 * (lo + hi)
    for _ in range(3):
        dp = 12.0 * u**2 + 2.0 * (4.0 * F - 3.0) * u
        step = np.where(dp != 0.0, p(u) / np.where(dp != 0.0, dp, 1.0), 0.0)
        u = np.clip(u - step, lo, hi)
    z = 1.0 - u
    return z if z.ndim else float(z)


def z_wlc(force_pN, A_nm, kT, model: str = "marko-siggia"):
    """Relative extension at zero turns for the chosen WLC model (see :data:`WLC_MODELS`)."""
    if model == "marko-siggia":
        return z_marko_siggia(force_pN, A_nm, kT)
    if model == "asymptote":
        return z_asymptote(force_pN, A_nm, kT)
    raise DNAError(f"unknown WLC model {model!r}; choose one of {', '.join(WLC_MODELS)}")


def dz_dA(force_pN, A_nm, kT, model: str = "marko-siggia"):
    """Derivative of the model extension with respect to the persistence length (1/nm)."""
    f = np.asarray(force_pN, dtype=float)
    if model == "asymptote":
        return 0.5 * np.sqrt(kT / (4.0 * f)) * A_nm**-1.5
    if model == "marko-siggia":
        z = z_marko_siggia(f, A_nm, kT)
        return (f / kT) / (1.0 + 0.5 / (1.0 - z) ** 3)
    raise DNAError(f"unknown WLC model {model!r}; choose one of {', '.join(WLC_MODELS)}")


@dataclass(frozen=True)
class PersistenceFit:
    """Result of :func:`fit_persistence_length`.

    Attributes
    ----------
    A_nm, A_err : float
        Fitted persistence length and its standard uncertainty (nm).
    dA_dz0 : ndarray
        Sensitivity of the fitted A to each input ``z0`` (used to propagate the
        correlation between A and the per-force extensions).
    model : str
        WLC model used.
    residuals : ndarray
        ``z0 - z_model`` at the fitted A.
    offset_z, offset_err_z, doffset_dz0, cov_A_offset
        With ``fit_offset``: the fitted extension offset (units of z), its uncertainty,
        its sensitivity to each z0, and its covariance with A.
    """

    A_nm: float
    A_err: float
    dA_dz0: np.ndarray
    model: str
    residuals: np.ndarray
    offset_z: float = 0.0
    offset_err_z: float = 0.0
    doffset_dz0: np.ndarray | None = None
    cov_A_offset: float = 0.0


def _fit_with_offset(f, z, w, weighted, kT, model, A_guess) -> PersistenceFit:
    """A and a common offset delta: ``z0_i = z_model(f_i, A) + delta`` (weighted LS)."""
    if f.size < 3:
        raise DNAError(f"fitting an extension offset with A needs >= 3 forces, got {f.size}")
    sw = np.sqrt(w)

    def resid(p):
        return sw * (z - z_wlc(f, np.exp(p[0]), kT, model) - p[1])

    sol = least_squares(resid, x0=[np.log(A_guess), 0.0], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    A, delta = float(np.exp(sol.x[0])), float(sol.x[1])
    X = np.column_stack([dz_dA(f, A, kT, model), np.ones_like(z)])  # d model / d(A, delta)
    info = X.T @ (w[:, None] * X)
    cov = np.linalg.inv(info)
    r = z - z_wlc(f, A, kT, model) - delta
    dof = f.size - 2
    if weighted:
        if dof > 0:
            cov = cov * max(1.0, float(np.sum(w * r**2)) / dof)
    else:
        cov = cov * (float(np.sum(r**2)) / dof if dof > 0 else 0.0)
    sens = np.linalg.solve(info, X.T * w)  # d(A, delta) / d z0_i
    log.info(
        "persistence length + offset fit (%s): A = %.4g +- %.2g nm, offset %.3g +- %.2g "
        "(units of z) from %d forces",
        model,
        A,
        np.sqrt(cov[0, 0]),
        delta,
        np.sqrt(cov[1, 1]),
        f.size,
    )
    return PersistenceFit(
        A_nm=A,
        A_err=float(np.sqrt(cov[0, 0])),
        dA_dz0=sens[0],
        model=model,
        residuals=r,
        offset_z=delta,
        offset_err_z=float(np.sqrt(cov[1, 1])),
        doffset_dz0=sens[1],
        cov_A_offset=float(cov[0, 1]),
    )


def fit_persistence_length(
    forces_pN,
    z0,
    kT: float,
    z0_err=None,
    model: str = "marko-siggia",
    A_guess: float = 50.0,
    fit_offset: bool = False,
) -> PersistenceFit:
    """Fit the persistence length A to the zero-turn extensions ``z0(f)``.

    Weighted least squares on ``z0_i - z_model(f_i, A)``.  If every ``z0_err`` is
    positive the weights are ``1/z0_err^2`` and the covariance is inflated by the
    reduced chi-square when that exceeds one (Birge ratio); otherwise the fit is
    unweighted and the error comes from the scatter of the residuals.

    Parameters
    ----------
    forces_pN, z0 : array_like
        Forces (pN) and zero-turn relative extensions, one per force.
    kT : float
        Thermal energy (pN nm).
    z0_err : array_like, optional
        Standard uncertainties of ``z0``.
    model : {"marko-siggia", "asymptote"}
        WLC relation.
    A_guess : float
        Starting value (nm).

    Returns
    -------
    PersistenceFit
    """
    f = _check_positive("force", forces_pN).ravel()
    z = np.asarray(z0, dtype=float).ravel()
    if f.size != z.size or f.size < 1:
        raise DNAError("need one zero-turn extension per force to fit the persistence length")
    if np.any(~np.isfinite(z)) or np.any(z <= 0) or np.any(z >= 1):
        raise DNAError(f"zero-turn extensions must lie in (0, 1) to fit A, got {z.tolist()}")
    if model not in WLC_MODELS:
        raise DNAError(f"unknown WLC model {model!r}; choose one of {', '.join(WLC_MODELS)}")
    if z0_err is not None:
        e = np.asarray(z0_err, dtype=float).ravel()
        weighted = bool(e.size == z.size and np.all(np.isfinite(e)) and np.all(e > 0))
    else:
        weighted = False
    w = 1.0 / e**2 if weighted else np.ones_like(z)
    sw = np.sqrt(w)
    if fit_offset:
        return _fit_with_offset(f, z, w, weighted, kT, model, A_guess)

    def resid(logA):
        return sw * (z - z_wlc(f, np.exp(logA[0]), kT, model))

    sol = least_squares(resid, x0=[np.log(A_guess)], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    A = float(np.exp(sol.x[0]))
    J = dz_dA(f, A, kT, model)
    info = float(np.sum(w * J**2))
    r = z - z_wlc(f, A, kT, model)
    dof = f.size - 1
    if weighted:
        var = 1.0 / info
        if dof > 0:
            chi2r = float(np.sum(w * r**2)) / dof
            var *= max(1.0, chi2r)
    else:
        var = float(np.sum(r**2)) / dof / info if dof > 0 else 0.0
    dA = w * J / info
    log.info(
        "persistence length fit (%s): A = %.4g +- %.2g nm from %d forces",
        model,
        A,
        np.sqrt(var),
        f.size,
    )
    return PersistenceFit(A_nm=A, A_err=float(np.sqrt(var)), dA_dz0=dA, model=model, residuals=r)
