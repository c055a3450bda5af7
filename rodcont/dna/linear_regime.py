"""Detection and fit of the linear (plectonemic) regime of one response curve.

On the positive-supercoiling side (turns ``n >= 0``) a magnetic-tweezer curve is a
plateau at ``z(0)``, a curved transition (buckling), then a straight descending line
(the plectonemic regime, paper eq. (15)).  The automatic detection is a segmented fit:

1. a robust noise estimate ``s`` from the deviations of each point from the chord of
   its neighbours (median absolute deviation, insensitive to a few curved points);
2. a continuous two-segment ("hinge") fit ``z = c + b max(0, n - n_b)`` locating the
   buckling region and checking that the curve does descend (else
   :class:`NoLinearRegimeError`);
3. among all windows of consecutive points after ``n_b``, the longest one whose
   straight-line fit passes two tests at the noise level ``s``: no significant
   quadratic term (``|c2| / se(c2) <= curvature_threshold``) and a chi-square within
   ``chi2_sigma`` standard deviations of its expectation.  Ties go to the smaller
   residual.

The straight-line fit on the window gives the slope, the intercept at ``n = 0`` and
their covariance (ordinary least squares, noise from the window residuals).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from .errors import NoLinearRegimeError

__all__ = [
    "DetectionOptions",
    "LinearFit",
    "robust_noise",
    "fit_line",
    "detect_linear_regime",
    "hinge_breakpoint",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectionOptions:
    """Tuning of :func:`detect_linear_regime`.

    Attributes
    ----------
    min_points : int
        Smallest accepted window.
    curvature_threshold : float
        Largest accepted |quadratic coefficient| / its standard error.
    chi2_sigma : float
        Accepted excess of the window chi-square, in standard deviations ``sqrt(2 dof)``.
    noise : float, optional
        Known noise standard deviation of ``z``; estimated from the data when None.
    drop_significance : float
        The fitted descent over the post-buckling range must exceed this many noise
        standard deviations.
    noise_floor : float
        Relative floor of the noise estimate (noise-free synthetic data).
    edge_threshold : float
        Edge points are trimmed while the mean residual of the first (last) ``q``
        points, predicted from the rest of the window, exceeds this many standard
        errors (one-sided below the line at the start, two-sided at the end).
    guard_fraction : float
        After the tests, this fraction of the window is dropped at its start (the side
        of the buckling transition) as a guard band.
    """

    min_points: int = 6
    curvature_threshold: float = 3.0
    chi2_sigma: float = 3.0
    noise: float | None = None
    drop_significance: float = 10.0
    noise_floor: float = 1e-10
    edge_threshold: float = 2.5
    guard_fraction: float = 0.2


@dataclass(frozen=True)
class LinearFit:
    """Straight-line fit ``z = intercept + slope * x`` on a window of one curve.

    ``x`` is in the units the caller used (turns in :mod:`rodcont.dna.extract`).
    """

    slope: float
    intercept: float
    slope_err: float
    intercept_err: float
    cov: np.ndarray
    x_min: float
    x_max: float
    n_points: int
    residual_std: float
    automatic: bool
    noise_estimate: float = float("nan")
    indices: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


def robust_noise(x, y) -> float:
    """Noise estimate from the deviation of each point from its neighbours' chord.

    For sorted ``x`` and independent noise of standard deviation ``s`` the deviation
    ``d_i = y_i - (a y_{i-1} + b y_{i+1})`` (linear interpolation weights ``a + b = 1``)
    has variance ``s^2 (1 + a^2 + b^2)``; a smooth trend contributes only at the few
    curved points, which the median absolute deviation ignores.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size < 3:
        return float("nan")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    span = x[2:] - x[:-2]
    ok = span > 0
    if not np.any(ok):
        return float("nan")
    b = (x[1:-1] - x[:-2])[ok] / span[ok]
    a = 1.0 - b
    d = y[1:-1][ok] - (a * y[:-2][ok] + b * y[2:][ok])
    d = d / np.sqrt(1.0 + a**2 + b**2)
    return float(1.4826 * np.median(np.abs(d)))


def fit_line(
    x, y, *, automatic: bool = False, noise_estimate: float = float("nan"), indices=None
) -> LinearFit:
    """Ordinary least-squares line with covariance from the residual variance."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    m = x.size
    if m < 3:
        raise NoLinearRegimeError(f"a line fit needs at least 3 points, got {m}")
    xm = x.mean()
    u = x - xm
    suu = float(np.sum(u * u))
    if suu <= 0:
        raise NoLinearRegimeError("all points of the window have the same number of turns")
    slope = float(np.sum(u * y) / suu)
    ybar = float(y.mean())
    intercept = ybar - slope * xm
    r = y - (ybar + slope * u)
    s2 = float(np.sum(r * r)) / (m - 2)
    var_slope = s2 / suu
    var_mean = s2 / m
    var_int = var_mean + xm**2 * var_slope
    cov_si = -xm * var_slope
    cov = np.array([[var_slope, cov_si], [cov_si, var_int]])
    return LinearFit(
        slope=slope,
        intercept=float(intercept),
        slope_err=float(np.sqrt(var_slope)),
        intercept_err=float(np.sqrt(var_int)),
        cov=cov,
        x_min=float(x.min()),
        x_max=float(x.max()),
        n_points=m,
        residual_std=float(np.sqrt(s2)),
        automatic=automatic,
        noise_estimate=float(noise_estimate),
        indices=np.asarray(indices if indices is not None else np.arange(m), dtype=int),
    )


def _hinge_fit(x, y, min_after: int):
    """Best continuous plateau + line model over breakpoints at the data abscissae.

    ``x`` sorted.  For the breakpoint ``x[k-1]`` the regressor ``h = max(0, x - x[k-1])``
    is non-zero only on the suffix ``j >= k``, so the normal equations of every
    breakpoint come from suffix sums (vectorised, O(n)).
    """
    n = x.size
    x0, y0 = float(x[0]), float(np.mean(y))  # shifts that limit cancellation in rss
    x, y = x - x0, y - y0
    ks = np.arange(1, n - min_after + 1)
    xb = x[ks - 1]
    cs = lambda v: np.concatenate([np.cumsum(v[::-1])[::-1], [0.0]])  # noqa: E731
    S1, S2, Sxy = cs(x)[ks], cs(x * x)[ks], cs(x * y)[ks]
    Sy_suf = cs(y)[ks]
    m = (n - ks).astype(float)
    sh = S1 - m * xb
    shh = S2 - 2 * xb * S1 + m * xb * xb
    shy = Sxy - xb * Sy_suf
    sy, syy = float(np.sum(y)), float(np.sum(y * y))
    det = n * shh - sh * sh
    with np.errstate(invalid="ignore", divide="ignore"):
        b = (n * shy - sh * sy) / det
        c = (sy - b * sh) / n
        rss = syy - c * sy - b * shy
    rss = np.where(det > 1e-300 * max(1.0, n * float(np.max(shh))), rss, np.inf)
    k = int(np.argmin(rss))
    return float(rss[k]), float(xb[k]) + x0, float(c[k]) + y0, float(b[k])


def hinge_breakpoint(turns, z, min_after: int = 6) -> float | None:
    """Breakpoint (turns) of the best plateau + line fit on the ``n >= 0`` side.

    A first guess of where buckling starts, used to size the top window of the
    z(0) fit; None when there are too few points or the fitted line does not descend.
    """
    n = np.asarray(turns, dtype=float)
    y = np.asarray(z, dtype=float)
    pos = np.flatnonzero(n >= 0)
    order = pos[np.argsort(n[pos], kind="stable")]
    x, y = n[order], y[order]
    if x.size < min_after + 3:
        return None
    _, xb, _, b = _hinge_fit(x, y, min_after)
    return float(xb) if b < 0 and xb > 0 else None


def _window_stats(x, y, m: int, starts: np.ndarray):
    """Vectorised linear and quadratic fit statistics of the windows [s, s + m)."""
    idx = starts[:, None] + np.arange(m)[None, :]
    X = x[idx]
    Y = y[idx]
    u = X - X.mean(axis=1, keepdims=True)
    scale = np.sqrt(np.mean(u * u, axis=1, keepdims=True))
    u = u / scale
    yc = Y - Y.mean(axis=1, keepdims=True)
    suu = np.sum(u * u, axis=1)
    b1 = np.sum(u * yc, axis=1) / suu
    r = yc - b1[:, None] * u
    rss = np.sum(r * r, axis=1)
    # orthogonal quadratic basis: p2 = u^2 - mean(u^2) - (sum u^3 / sum u^2) u
    u2 = u * u
    p2 = u2 - u2.mean(axis=1, keepdims=True) - (np.sum(u2 * u, axis=1) / suu)[:, None] * u
    spp = np.sum(p2 * p2, axis=1)
    c2 = np.sum(p2 * r, axis=1) / np.where(spp > 0, spp, 1.0)
    slope = b1 / scale[:, 0]
    return rss, c2, np.sqrt(np.where(spp > 0, spp, np.inf)), slope


def _edge_statistic(x, y, s: float, side: str) -> float:
    """Largest standardised mean residual of the first (or last) q points, q <= m/3.

    Each group of ``q`` edge points is compared with the line fitted to the other
    points (prediction residual, with the prediction variance).  For the start the
    statistic is signed so that a group *below* the line (a rounded buckling corner)
    counts positive; for the end it is the absolute value.  All q at once from prefix
    and suffix sums (shifted by the window mean against cancellation).
    """
    m = x.size
    if side == "end":
        x, y = x[::-1], y[::-1]
    qmax = min(max(1, m // 3), m - 3)
    if qmax < 1:
        return -np.inf
    x = x - x.mean()
    y = y - y.mean()
    q = np.arange(1, qmax + 1)
    cx, cy = np.cumsum(x), np.cumsum(y)
    cxx, cxy = np.cumsum(x * x), np.cumsum(x * y)
    Tx, Ty, Txx, Txy = cx[-1], cy[-1], cxx[-1], cxy[-1]
    nr = (m - q).astype(float)
    sx, sy = Tx - cx[q - 1], Ty - cy[q - 1]
    sxx, sxy = Txx - cxx[q - 1], Txy - cxy[q - 1]
    xm, ym = sx / nr, sy / nr
    suu = sxx - nr * xm * xm
    b = (sxy - nr * xm * ym) / suu
    xq, yq = cx[q - 1] / q, cy[q - 1] / q
    e = yq - (ym + b * (xq - xm))
    var = s**2 * (1.0 / q + 1.0 / nr + (xq - xm) ** 2 / suu)
    t = e / np.sqrt(var)
    stat = -t if side == "start" else np.abs(t)
    return float(np.max(stat))


def detect_linear_regime(
    turns, z, options: DetectionOptions | None = None, label: str = ""
) -> LinearFit:
    """Find and fit the linear plectonemic regime of one curve (positive turns side).

    Parameters
    ----------
    turns : array_like
        Number of turns ``n`` of every point (any order; points with ``n < 0`` are
        ignored).
    z : array_like
        Relative extension of every point.
    options : DetectionOptions, optional
        Detection thresholds.
    label : str
        Name of the curve in error messages (e.g. "f = 0.25 pN").

    Returns
    -------
    LinearFit
        The fit on the chosen window; ``indices`` refer to the input arrays.

    Raises
    ------
    NoLinearRegimeError
        If the curve does not descend significantly, or no window passes the tests.
    """
    opt = options or DetectionOptions()
    where = f" ({label})" if label else ""
    n_all = np.asarray(turns, dtype=float)
    z_all = np.asarray(z, dtype=float)
    pos = np.flatnonzero(n_all >= 0)
    order = pos[np.argsort(n_all[pos], kind="stable")]
    x, y = n_all[order], z_all[order]
    mp = opt.min_points
    if x.size < mp + 3:
        raise NoLinearRegimeError(
            f"no linear regime{where}: only {x.size} points at n >= 0, need at least {mp + 3}"
        )
    scale = max(float(np.max(np.abs(y))), 1e-300)
    s = opt.noise if opt.noise is not None else robust_noise(x, y)
    if not np.isfinite(s):
        s = 0.0
    s = max(s, opt.noise_floor * scale)

    rss_h, xb, c_h, b_h = _hinge_fit(x, y, mp)
    drop = -b_h * (x[-1] - xb)
    if not (b_h < 0 and drop > opt.drop_significance * s):
        raise NoLinearRegimeError(
            f"no linear regime{where}: the extension does not decrease significantly with "
            f"the turns (hinge-fit slope {b_h:.3g} per turn, drop {drop:.3g} vs noise {s:.3g})"
        )
    first = int(np.searchsorted(x, xb, side="left"))
    npost = x.size - first
    chosen = None
    for m in range(npost, mp - 1, -1):
        starts = np.arange(first, x.size - m + 1)
        rss, c2, sqrt_spp, slope = _window_stats(x, y, m, starts)
        dof = m - 2
        ok_chi = rss / s**2 <= dof + opt.chi2_sigma * np.sqrt(2.0 * dof)
        ok_curv = np.abs(c2) * sqrt_spp / s <= opt.curvature_threshold
        ok = ok_chi & ok_curv & (slope < 0)
        if np.any(ok):
            cand = np.flatnonzero(ok)
            k = cand[np.argmin(rss[cand])]
            chosen = (int(starts[k]), m)
            break
    if chosen is None:
        raise NoLinearRegimeError(
            f"no linear regime{where}: no window of >= {mp} consecutive points after the "
            f"buckling region (n > {xb:.4g} turns) is straight at the noise level {s:.3g}; "
            f"give the window by hand"
        )
    i0, m = chosen
    # trim edge points that deviate systematically (rounded corner / end effects)
    while (
        m > mp and _edge_statistic(x[i0 : i0 + m], y[i0 : i0 + m], s, "start") > opt.edge_threshold
    ):
        i0, m = i0 + 1, m - 1
    while m > mp and _edge_statistic(x[i0 : i0 + m], y[i0 : i0 + m], s, "end") > opt.edge_threshold:
        m -= 1
    # guard band: the points that drove the decisions above are not used in the fit,
    # which removes most of the selection bias (see docs/dna.md)
    guard = int(round(opt.guard_fraction * m))
    guard = min(guard, max(0, m - mp))
    i0, m = i0 + guard, m - guard
    sel = np.arange(i0, i0 + m)
    fit = fit_line(x[sel], y[sel], automatic=True, noise_estimate=s, indices=order[sel])
    if m < 0.25 * npost:
        log.warning(
            "linear regime%s: chosen window [%g, %g] turns holds only %d of %d "
            "post-buckling points; check it or give --window",
            where,
            fit.x_min,
            fit.x_max,
            m,
            npost,
        )
    log.info(
        "linear regime%s: window [%g, %g] turns, %d points, slope %.5g +- %.2g /turn",
        where,
        fit.x_min,
        fit.x_max,
        m,
        fit.slope,
        fit.slope_err,
    )
    return fit
