"""Joint error propagation over all forces, and the combined K3/K0.

The independent error sources are

* per force ``i``: the fit errors ``e_i`` of ``(z0_i, alpha_i, z_beta_i)`` with their
  3x3 covariance (top fit, line fit, hat centre);
* the persistence length: its given uncertainty, or, when A is fitted, the part of the
  fit's variance not explained by the z0 errors (the Birge inflation);
* an extension offset ``delta`` (nm) common to every point of every curve (the
  bead-height reference; a linear drift over symmetric up/down sweeps acts as an offset
  of half the drift): it shifts every ``z0_i`` and ``z_beta_i`` by ``delta / L``, and a
  fitted A through ``dA/dz0``.

A fitted A depends on every ``z0_j``, so the results of different forces are
correlated; the full covariance of ``(theta_i, rho_i, K3/K0_i)`` over the forces is the
linear map of the sources.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

__all__ = [
    "JointCovariance",
    "propagate",
    "CombinedValue",
    "combine",
    "SharedFit",
    "shared_k3k0_fit",
]


@dataclass(frozen=True)
class JointCovariance:
    """Covariances from :func:`propagate`.

    ``params[i]`` is the 4x4 covariance of ``(z0_i, alpha_i, z_beta_i, K0)`` of force
    ``i``; ``results`` the ``3m x 3m`` covariance of ``(theta, rho, K3/K0)`` of all
    forces in order (NaN rows for forces without results); ``A_var`` the total variance
    of A (nm^2).
    """

    params: dict[int, np.ndarray]
    results: np.ndarray
    A_var: float
    full: np.ndarray | None = None
    index: dict[int, int] | None = None


def propagate(
    cov3: dict[int, np.ndarray],
    jac: dict[int, np.ndarray],
    m: int,
    *,
    dA_dz0: np.ndarray,
    A_var_extra: float,
    offset_var_z: float,
    kT: float,
    doff_dz0: np.ndarray | None = None,
    off_var_extra: float = 0.0,
) -> JointCovariance:
    """Linear propagation of the sources (module docstring) to every force.

    Parameters
    ----------
    cov3 : dict
        ``{i: 3x3 covariance of (z0_i, alpha_i, z_beta_i)}`` of every force that has a
        curve fit (also those that failed later: their z0 may enter a fitted A).
    jac : dict
        ``{i: 3x4 Jacobian of (theta, rho, K3/K0) w.r.t. (z0, alpha, z_beta, K0)}`` of
        the forces with results.
    m : int
        Number of forces.
    dA_dz0 : ndarray
        Sensitivity of A to each force's z0 (zeros when A is given).
    A_var_extra : float
        Variance of A not due to the z0 errors (nm^2).
    offset_var_z : float
        Variance of the common extension offset in units of z (``(sigma_delta / L)^2``).
    kT : float
        Thermal energy (K0 = A kT).
    doff_dz0, off_var_extra
        With a *fitted* extension offset (subtracted from every z0 and z_beta): its
        sensitivity to each z0 and its variance not due to the z0 errors.
    """
    src = sorted(cov3)
    ns = 3 * len(src) + 3  # e_i blocks, A extra, fitted-offset extra, offset
    S = np.zeros((ns, ns))
    for k, i in enumerate(src):
        S[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = cov3[i]
    S[-3, -3] = A_var_extra
    S[-2, -2] = off_var_extra
    S[-1, -1] = offset_var_z
    doff = np.zeros(m) if doff_dz0 is None else np.asarray(doff_dz0, float)
    # parameter map: q = (z0_i, alpha_i, z_beta_i for every i in src, A)
    N = np.zeros((3 * len(src) + 1, ns))
    for k, i in enumerate(src):
        N[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = np.eye(3)
        N[3 * k, -1] = N[3 * k + 2, -1] = 1.0
        N[3 * k, -2] = N[3 * k + 2, -2] = -1.0
        for kk, j in enumerate(src):  # the fitted offset is subtracted from z0, z_beta
            N[3 * k, 3 * kk] -= doff[j]
            N[3 * k + 2, 3 * kk] -= doff[j]
        N[-1, 3 * k] = dA_dz0[i]
    N[-1, -3] = 1.0
    N[-1, -1] = float(sum(dA_dz0[i] for i in src))
    P = N @ S @ N.T
    A_var = float(P[-1, -1])
    pos = {i: k for k, i in enumerate(src)}
    params = {}
    for i in jac:
        idx = [3 * pos[i], 3 * pos[i] + 1, 3 * pos[i] + 2, P.shape[0] - 1]
        C = P[np.ix_(idx, idx)].copy()
        C[3, :] *= kT
        C[:, 3] *= kT
        params[i] = C
    # results: Y_i = J_i (q_i, K0)
    R = np.full((3 * m, 3 * m), np.nan)
    rows = sorted(jac)
    G = np.zeros((3 * len(rows), P.shape[0]))
    for r, i in enumerate(rows):
        k = pos[i]
        G[3 * r : 3 * r + 3, 3 * k : 3 * k + 3] = jac[i][:, :3]
        G[3 * r : 3 * r + 3, -1] = jac[i][:, 3] * kT
    Y = G @ P @ G.T
    ridx = np.concatenate([[3 * i, 3 * i + 1, 3 * i + 2] for i in rows]) if rows else []
    if rows:
        R[np.ix_(ridx, ridx)] = Y
    Pk = P.copy()  # the full parameter covariance with K0 = A kT
    Pk[-1, :] *= kT
    Pk[:, -1] *= kT
    return JointCovariance(params=params, results=R, A_var=A_var, full=Pk, index=pos)


@dataclass(frozen=True)
class CombinedValue:
    """Weighted mean over forces, its error from the full covariance, and a chi2.

    ``chi2`` over ``dof`` tests whether the forces agree (K3/K0 may depend on the
    force: then ``chi2 / dof`` well above 1 says so and the mean is an average);
    ``err_scaled`` is ``err`` times ``sqrt(chi2 / dof)`` when that exceeds 1 (Birge).
    """

    value: float
    err: float
    chi2: float
    dof: int
    n_forces: int

    @property
    def p_value(self) -> float:
        from scipy.stats import chi2 as _chi2

        return float(_chi2.sf(self.chi2, self.dof)) if self.dof > 0 else float("nan")

    @property
    def err_scaled(self) -> float:
        return self.err * math.sqrt(max(1.0, self.chi2 / self.dof)) if self.dof > 0 else self.err


def combine(values, cov) -> CombinedValue:
    """Mean weighted by the inverse variances; error ``sqrt(w' V w)`` with the full V.

    Not the generalised-least-squares mean: with strongly correlated, scale-like errors
    (a shared A) the GLS mean can fall outside the range of the values (Peelle's
    pertinent puzzle: on the paper's Table 1 it gave 1.50 for values 1.58-2.01).  The
    inverse-variance weights are positive, so the mean stays within the values, and
    the full covariance still gives its error; ``chi2 = r' V^-1 r`` of the residuals.
    """
    y = np.asarray(values, float)
    V = np.asarray(cov, float)
    if y.size == 0:
        nan = float("nan")
        return CombinedValue(nan, nan, nan, 0, 0)
    w = 1.0 / np.diag(V)
    w = w / np.sum(w)
    mean = float(w @ y)
    r = y - mean
    Vi = np.linalg.pinv(V, hermitian=True)
    return CombinedValue(
        value=mean,
        err=math.sqrt(max(float(w @ V @ w), 0.0)),
        chi2=float(r @ Vi @ r),
        dof=int(y.size - 1),
        n_forces=int(y.size),
    )


@dataclass(frozen=True)
class SharedFit:
    """Global fit of one K3/K0 shared by the forces (see :func:`shared_k3k0_fit`)."""

    K3_over_K0: float
    K3_over_K0_err: float
    theta_rad: np.ndarray
    theta_rad_err: np.ndarray
    chi2: float
    dof: int
    forces: np.ndarray


def shared_k3k0_fit(
    joint: JointCovariance,
    values: dict[int, tuple[float, float, float]],
    K0: float,
    forces_pN,
    pitch_nm: float,
    phi3,
    k_start: float,
    max_nfev: int = 100,
) -> SharedFit:
    """Fit ``(z0_i, theta_i)`` per force and one K3/K0 (and K0) to all forces at once.

    The data are every force's ``(z0_i, alpha_i, z_beta_i)`` and K0 with their joint
    covariance (:func:`propagate`); the model is the paper's eqs. (15)-(16):
    ``alpha_i = -(4 pi z0_i / (H sin 2theta_i)) sqrt(K0 phi3(theta_i) / f_i)``,
    ``z_beta_i = z0_i (1 + (1/cos 2theta_i - 1) / K)``.  Generalised nonlinear least
    squares (whitened with the Cholesky factor); ``dof = m - 1``.  K0 is a parameter
    with its measurement when its variance is positive, else fixed.

    Raises
    ------
    ValueError
        Fewer than two forces, or no convergence within ``max_nfev`` evaluations (e.g.
        forces whose K3/K0 differ by many of their tiny errors).
    """
    from scipy.optimize import least_squares

    rows = sorted(values)
    m = len(rows)
    if m < 2:
        raise ValueError("a shared fit needs at least two forces")
    pos = joint.index
    sel = [3 * pos[i] + k for i in rows for k in range(3)]
    fitK0 = joint.full[-1, -1] > 0
    if fitK0:
        sel.append(joint.full.shape[0] - 1)
    V = joint.full[np.ix_(sel, sel)]
    d = np.array([v for i in rows for v in values[i]] + ([K0] if fitK0 else []))
    scale = np.sqrt(np.diag(V))
    # a fitted A is a linear function of the z0's: V can be singular; a relative jitter
    # of 1e-10 keeps that constraint (to 1e-5 of each sigma) and makes V invertible
    Lc = np.linalg.cholesky(V / np.outer(scale, scale) + 1e-10 * np.eye(len(sel)))
    f = np.asarray([forces_pN[i] for i in rows], float)
    from .extract import solve_theta

    th0 = np.array(
        [solve_theta(values[i][1], values[i][0], K0, forces_pN[i], pitch_nm, phi3) for i in rows]
    )
    p0 = np.concatenate([[values[i][0] for i in rows], th0, [k_start], [K0] if fitK0 else []])

    def model(p):
        z0, th, k = p[:m], p[m : 2 * m], p[2 * m]
        k0 = p[2 * m + 1] if fitK0 else K0
        alpha = -4 * np.pi * z0 / (pitch_nm * np.sin(2 * th)) * np.sqrt(k0 * phi3(th) / f)
        zb = z0 * (1 + (1 / np.cos(2 * th) - 1) / k)
        out = np.column_stack([z0, alpha, zb]).ravel()
        return np.concatenate([out, [k0]]) if fitK0 else out

    from scipy.linalg import solve_triangular

    def resid(p):
        return solve_triangular(Lc, (d - model(p)) / scale, lower=True)

    sol = least_squares(
        resid,
        p0,
        x_scale=np.maximum(np.abs(p0), 1e-12),
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=max_nfev,
    )
    if sol.status <= 0:
        raise ValueError(f"no convergence in {max_nfev} evaluations ({sol.message})")
    log.debug("shared K3/K0 fit: %d evaluations", sol.nfev)
    J = sol.jac
    cov = np.linalg.pinv(J.T @ J)
    chi2 = float(sol.fun @ sol.fun)
    return SharedFit(
        K3_over_K0=float(sol.x[2 * m]),
        K3_over_K0_err=float(np.sqrt(cov[2 * m, 2 * m])),
        theta_rad=sol.x[m : 2 * m].copy(),
        theta_rad_err=np.sqrt(np.diag(cov)[m : 2 * m]),
        chi2=chi2,
        dof=m - 1,
        forces=f,
    )
