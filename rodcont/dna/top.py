"""z(0) and the hat centre from a fit to the top of a response curve.

The paper needs ``z(0)``, the extension of the torsionally relaxed molecule.  Real
rotation grids rarely hold a sample at exactly ``n = 0`` and the encoder zero is often
off by a fraction of a turn, so ``z(0)`` is not read from one sample: a quadratic
``z = a + b u + c u^2`` (``u = n - n_ref``) is fitted by least squares to every point of
the top, ``|n - n_ref| <= half_width`` (repeated turns, both sweeps and any order
welcome).  Three ways of using it (``centre``):

* ``"fit"`` (default): if the curvature is significant (``c < 0`` and
  ``|c| / se(c) >= curvature_sigma``), the vertex is the hat centre
  ``n_c = n_ref - b / (2c)`` and ``z(0) = a - b^2 / (4c)`` its height; the window is
  re-centred on ``n_c`` and refitted until the centre moves by less than 1e-3 of the
  window.  Turns are then measured from ``n_c``.  If the top is too flat to locate its
  vertex, the centre stays at ``n = 0`` (the encoder zero is trusted) and ``z(0)`` is the
  fit's value there;
* ``"none"``: the encoder zero is trusted, ``z(0)`` is the fit's value at ``n = 0``;
* a number: the centre is given (turns), ``z(0)`` is the fit's value there.

Uncertainties come from the fit's covariance (residual variance, ``m - 3`` degrees of
freedom) by linear propagation; the covariance of ``z(0)`` and ``n_c`` is kept because
the plectonemic intercept, measured from ``n_c``, depends on ``n_c``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import DataError

__all__ = ["TopFit", "fit_top"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TopFit:
    """Result of :func:`fit_top`.

    Attributes
    ----------
    z0, z0_err : float
        Height of the top at the hat centre and its standard uncertainty.
    centre_turns, centre_err : float
        Hat centre in the input's turns (0 when not fitted) and its uncertainty.
    cov_z0_centre : float
        Covariance of ``z0`` and ``centre_turns``.
    centre_fitted : bool
        Whether the centre is the fitted vertex.
    curvature, curvature_t : float
        ``c`` (per turn squared) and ``|c| / se(c)``.
    n_points : int
        Points in the top window.
    turns_min, turns_max : float
        Extent of the top window (input turns).
    residual_std : float
        Residual standard deviation of the quadratic.
    quad_ref, quad_coef, quad_cov
        The fitted quadratic ``a + b u + c u^2``, ``u = n - quad_ref``, and its covariance
        (see :meth:`predict`).
    method : str
        One line saying how z(0) was obtained (written to the outputs).
    """

    z0: float
    z0_err: float
    centre_turns: float
    centre_err: float
    cov_z0_centre: float
    centre_fitted: bool
    curvature: float
    curvature_t: float
    n_points: int
    turns_min: float
    turns_max: float
    residual_std: float
    method: str
    quad_ref: float = 0.0
    quad_coef: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    quad_cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)), repr=False)

    def predict(self, turns) -> tuple[np.ndarray, np.ndarray]:
        """The top quadratic at ``turns`` (input turns) and its standard error."""
        u = np.asarray(turns, dtype=float) - self.quad_ref
        X = np.column_stack([np.ones_like(u), u, u * u])
        return X @ self.quad_coef, np.sqrt(np.einsum("ij,jk,ik->i", X, self.quad_cov, X))


def _quad_fit(u, y, s_floor: float):
    X = np.column_stack([np.ones_like(u), u, u * u])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ coef
    dof = u.size - 3
    s = max(math.sqrt(float(r @ r) / dof), s_floor)
    cov = s * s * np.linalg.inv(X.T @ X)
    return coef, cov, s


def fit_top(
    turns,
    z,
    *,
    half_width: float,
    centre="fit",
    min_points: int = 5,
    curvature_sigma: float = 3.0,
    noise_floor: float = 1e-10,
    label: str = "",
) -> TopFit:
    """Fit the top of one curve (see the module docstring).

    Parameters
    ----------
    turns, z : array_like
        Finite turns and extensions (any order, repeats allowed).
    half_width : float
        Half-width of the top window in turns.
    centre : {"fit", "none"} or float
        How the hat centre is obtained.
    min_points : int
        Fewest points (and at least 3 distinct turns) in the top window.
    curvature_sigma : float
        Significance the curvature needs for the vertex to be used as the centre.
    noise_floor : float
        Relative floor of the residual standard deviation (noise-free data).
    label : str
        Curve name for messages.

    Raises
    ------
    DataError
        Too few points in the window.
    """
    n = np.asarray(turns, dtype=float)
    y = np.asarray(z, dtype=float)
    where = f"{label}: " if label else ""
    if not half_width > 0:
        raise DataError(f"{where}top window half-width must be positive, got {half_width!r}")
    if isinstance(centre, str):
        if centre not in ("fit", "none"):
            raise DataError(f"{where}centre must be 'fit', 'none' or a number, got {centre!r}")
        ref = 0.0
    else:
        ref = float(centre)
    fit_centre = centre == "fit"
    previous = None
    for _ in range(20):
        sel = np.abs(n - ref) <= half_width
        m = int(np.count_nonzero(sel))
        distinct = np.unique(n[sel]).size
        if m < min_points or distinct < 3:
            raise DataError(
                f"{where}only {m} point(s) ({distinct} distinct turns) within {half_width:.4g} "
                f"turns of n = {ref:.4g}; need {min_points} and 3 distinct turns to fit the top "
                f"for z(0)"
            )
        u = n[sel] - ref
        s_floor = noise_floor * max(float(np.max(np.abs(y[sel]))), 1e-300)
        coef, cov, s = _quad_fit(u, y[sel], s_floor)
        a, b, c = (float(v) for v in coef)
        se_c = math.sqrt(cov[2, 2])
        t = abs(c) / se_c if se_c > 0 else math.inf
        resolved = fit_centre and c < 0 and t >= curvature_sigma
        if not resolved:
            break
        uc = -b / (2 * c)
        # re-centre the window on the vertex until it holds the same points (the vertex
        # of a quadratic does not depend on where its expansion point lies)
        if previous is not None and np.array_equal(sel, previous):
            break
        if abs(uc) <= 1e-3 * half_width:
            break
        previous = sel
        ref += math.copysign(min(abs(uc), half_width), uc)
    sel_n = n[sel]
    if resolved:
        uc = -b / (2 * c)
        z0 = a - b * b / (4 * c)
        jz = np.array([1.0, -b / (2 * c), b * b / (4 * c * c)])
        jn = np.array([0.0, -1.0 / (2 * c), b / (2 * c * c)])
        ctr = ref + uc
        var_z, var_n, cov_zn = jz @ cov @ jz, jn @ cov @ jn, jz @ cov @ jn
        method = (
            f"vertex of a quadratic fitted to {m} points within {half_width:.3g} turns "
            f"of the centre (curvature {t:.1f} sigma); turns measured from the centre"
        )
    else:
        # value of the fit at the reference (the encoder zero or the given centre)
        ctr = ref if not fit_centre else 0.0
        if fit_centre and ref != 0.0:
            # a provisional shift that did not converge to a resolved vertex: refit at 0
            return fit_top(
                n,
                y,
                half_width=half_width,
                centre="none",
                min_points=min_points,
                curvature_sigma=curvature_sigma,
                noise_floor=noise_floor,
                label=label,
            )
        z0 = a
        var_z, var_n, cov_zn = cov[0, 0], 0.0, 0.0
        why = (
            "centre given"
            if not isinstance(centre, str)
            else "encoder zero trusted"
            if centre == "none"
            else f"top too flat to locate its centre (curvature {t:.1f} sigma), encoder zero "
            f"trusted"
        )
        method = (
            f"quadratic fitted to {m} points within {half_width:.3g} turns of "
            f"n = {ctr:.4g}, its value there ({why})"
        )
    log.info(
        "%sz(0) = %.6g +- %.2g, hat centre %.4g +- %.2g turns: %s",
        where,
        z0,
        math.sqrt(max(var_z, 0)),
        ctr,
        math.sqrt(max(var_n, 0)),
        method,
    )
    return TopFit(
        z0=float(z0),
        z0_err=float(math.sqrt(max(var_z, 0.0))),
        centre_turns=float(ctr),
        centre_err=float(math.sqrt(max(var_n, 0.0))),
        cov_z0_centre=float(cov_zn),
        centre_fitted=bool(resolved),
        curvature=float(c),
        curvature_t=float(t),
        n_points=m,
        turns_min=float(sel_n.min()),
        turns_max=float(sel_n.max()),
        residual_std=float(s),
        method=method,
        quad_ref=float(ref),
        quad_coef=np.asarray(coef, float),
        quad_cov=np.asarray(cov, float),
    )
