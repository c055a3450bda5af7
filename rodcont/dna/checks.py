"""Plausibility checks of one force's extraction, giving its status.

Every force ends with a status: ``ok``, ``warning`` (the numbers are given, with the
reasons to doubt them) or ``failed`` (no numbers, only the reason).  Checks that make a
result meaningless fail it; checks against typical DNA values only warn.

Failing checks (the data cannot support the inversion):

* ``z(0)`` outside ``[z0_min_failed, 1]``: the extension is not a fraction of the
  contour length (extension in um under an nm column, wrong length);
* the window starts before the buckling point ``n_b = (z_beta - z(0)) / |slope|``
  (where the plectonemic line meets z(0)): the fitted part is the rounded top, e.g.
  a rotation range that stops short of the plectonemic regime;
* the line descends by less than ``min_drop`` z(0) from the buckling point to the end
  of the window (the pre-buckling slope of a rounded top fitted as the line);
* the window continues the top: its points lie less than ``top_separation`` standard
  errors below the extrapolated top quadratic (the plateau z(0) if the top's curvature
  is not significant), i.e. the range ends before buckling;
* the window is curved: its quadratic term, tested at the point-to-point noise of the
  curve, exceeds ``curvature_fail`` standard errors (a window over the corner or the
  end plateau).

Warnings: curvature above ``curvature_warn``; residuals above ``residual_ratio`` times
the point-to-point noise (drift, hysteresis between sweeps); theta, rho or K3/K0
outside typical ranges; K3/K0 with a relative error above ``k3k0_rel_err``; z(0) below
``z0_min_warn``; a window holding under a quarter of the post-buckling points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .linear_regime import robust_noise

__all__ = ["PlausibilityOptions", "curvature_significance", "check_curve", "check_result"]


@dataclass(frozen=True)
class PlausibilityOptions:
    """Thresholds of the checks (see the module docstring)."""

    z0_min_failed: float = 0.05
    z0_min_warn: float = 0.2
    curvature_warn: float = 3.0
    curvature_fail: float = 5.0
    residual_ratio: float = 2.0
    theta_range: tuple[float, float] = (0.1, 0.7)
    rho_min_nm: float = 1.0  # DNA radius: the ply cannot be thinner
    k3k0_range: tuple[float, float] = (0.3, 5.0)
    k3k0_rel_err: float = 0.5
    min_window_share: float = 0.25
    top_separation: float = 5.0
    min_drop: float = 0.05


def curvature_significance(x, y, noise: float) -> float:
    """``|c2| / se(c2)`` of a quadratic term added to the line through ``(x, y)``."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.size < 4 or not noise > 0:
        return 0.0
    u = x - x.mean()
    u = u / max(np.sqrt(np.mean(u * u)), 1e-300)
    X = np.column_stack([np.ones_like(u), u, u * u])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    cov = noise**2 * np.linalg.inv(X.T @ X)
    return float(abs(coef[2]) / math.sqrt(cov[2, 2]))


def check_curve(analysis, opt: PlausibilityOptions) -> tuple[list[str], list[str]]:
    """Checks that need no K0: returns ``(failures, warnings)`` (messages)."""
    fail, warn = [], []
    a = analysis
    if not (opt.z0_min_failed <= a.z0 <= 1.0):
        fail.append(
            f"z(0) = {a.z0:.4g} is not a fraction of the contour length (extension "
            f"in um instead of nm, or a wrong contour length?)"
        )
        return fail, warn
    if a.z0 < opt.z0_min_warn:
        warn.append(f"z(0) = {a.z0:.3g} is low for stretched DNA (units, contour length?)")
    fit = a.fit
    slope = fit.slope
    if slope < 0:
        n_b = (a.z_beta - a.z0) / (-slope)
        drop = -slope * (fit.x_max - max(n_b, 0.0)) / a.z0
        if drop < opt.min_drop:
            fail.append(
                f"the line descends only {drop:.1%} of z(0) between its buckling point "
                f"{n_b:.4g} and the window end {fit.x_max:.4g} turns: no plectonemic regime "
                f"was reached (extend the rotation range)"
            )
        elif fit.x_min < n_b:
            fail.append(
                f"the window [{fit.x_min:.4g}, {fit.x_max:.4g}] turns starts before the "
                f"buckling point {n_b:.4g} turns where its line meets z(0): it is not the "
                f"plectonemic regime (rotation range too short, or a window on the top?)"
            )
    nc = a.centred_turns
    idx = fit.indices
    if a.top is not None and idx.size:
        # a plectonemic window lies far below the continuation of the top; a window on
        # the rounded top itself (range too short to reach buckling) does not
        if a.top.curvature < 0 and a.top.curvature_t >= 3.0:
            pred, se = a.top.predict(a.turns[idx])
        else:  # a flat top: its extrapolation is the plateau z(0)
            pred, se = np.full(idx.size, a.z0), np.full(idx.size, a.z0_err)
        dev = float(np.mean(a.z[idx] - pred))
        var = float(np.mean(se) ** 2 + a.top.residual_std**2 / idx.size)
        t_top = -dev / math.sqrt(var) if var > 0 else math.inf
        if t_top < opt.top_separation:
            fail.append(
                f"the window [{fit.x_min:.4g}, {fit.x_max:.4g}] turns continues the top of the "
                f"curve ({t_top:.1f} sigma below its extrapolation): no plectonemic regime "
                f"was reached (extend the rotation range)"
            )
    noise = robust_noise(nc, a.z)
    # floor: noise-free data must not make rounding errors significant
    noise = max(noise if np.isfinite(noise) else 0.0, 1e-9 * float(np.max(np.abs(a.z))))
    if noise > 0:
        t = curvature_significance(nc[idx], a.z[idx], noise)
        if t > opt.curvature_fail:
            fail.append(
                f"the window is curved (quadratic term {t:.1f} sigma at the "
                f"point-to-point noise): it takes in the corner or the end plateau"
            )
        elif t > opt.curvature_warn:
            warn.append(f"the window is slightly curved (quadratic term {t:.1f} sigma)")
        ratio = fit.residual_std / noise
        if ratio > opt.residual_ratio:
            warn.append(
                f"window residuals {ratio:.1f}x the point-to-point noise (drift, "
                f"hysteresis between sweeps?)"
            )
    post = int(np.count_nonzero(nc >= max(fit.x_min - 1e-12, 0.0)))
    if fit.automatic and post and fit.n_points < opt.min_window_share * post:
        warn.append(f"the window holds only {fit.n_points} of {post} post-buckling points")
    return fail, warn


def check_result(
    theta: float, rho: float, k3k0: float, k3k0_err: float, opt: PlausibilityOptions
) -> list[str]:
    """Warnings on the extracted values."""
    warn = []
    lo, hi = opt.theta_range
    if not lo <= theta <= hi:
        warn.append(f"theta = {theta:.3g} rad is outside the usual [{lo:g}, {hi:g}]")
    if rho < opt.rho_min_nm:
        warn.append(f"rho = {rho:.3g} nm is below the DNA radius ({opt.rho_min_nm:g} nm)")
    lo, hi = opt.k3k0_range
    if not lo <= k3k0 <= hi:
        warn.append(f"K3/K0 = {k3k0:.3g} is outside the usual [{lo:g}, {hi:g}]")
    if k3k0 > 0 and k3k0_err / k3k0 > opt.k3k0_rel_err:
        warn.append(f"K3/K0 is poorly determined (relative error {k3k0_err / k3k0:.0%})")
    return warn
