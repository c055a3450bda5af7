"""Printed summary of an extraction (the table the ``extract`` command prints)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from .extract import ExtractionResult

__all__ = ["summary_table", "format_value", "write_covariance_csv"]


def format_value(v: float, e: float) -> str:
    """``v ± e`` with the value rounded to two significant digits of the error."""
    if not math.isfinite(v):
        return "-"
    if not (math.isfinite(e) and e > 0):
        return f"{v:.4g}"
    d = max(0, 1 - int(math.floor(math.log10(e))))
    return f"{v:.{d}f} ± {e:.{d}f}"


def summary_table(result: ExtractionResult) -> str:
    """One line per force: status, theta, rho, K3/K0, slope, buckling, hat centre."""
    cols = [
        ("f (pN)", 7),
        ("status", 8),
        ("theta (rad)", 19),
        ("rho (nm)", 16),
        ("K3/K0", 15),
        ("slope (nm/turn)", 16),
        ("buckling (turns)", 16),
        ("centre (turns)", 15),
    ]
    lines = ["  ".join(f"{c:<{w}}" for c, w in cols)]
    notes = []
    for r in result.forces:
        cells = [
            f"{r.force_pN:g}",
            r.status,
            format_value(r.theta_rad, r.theta_rad_err),
            format_value(r.rho_nm, r.rho_nm_err),
            format_value(r.K3_over_K0, r.K3_over_K0_err),
            format_value(r.slope_nm_per_turn, r.slope_nm_per_turn_err),
            format_value(r.buckling_turns, r.buckling_turns_err),
            format_value(r.hat_centre_turns, r.hat_centre_turns_err),
        ]
        lines.append("  ".join(f"{c:<{w}}" for c, (_, w) in zip(cells, cols, strict=True)))
        if r.status_reason:
            notes.append(f"  f = {r.force_pN:g} pN {r.status}: {r.status_reason}")
    comb = result.combined_K3_over_K0
    if comb is not None and comb.n_forces > 0:
        agree = (
            f", chi2 = {comb.chi2:.3g} / {comb.dof} dof (p = {comb.p_value:.2g})"
            if comb.dof > 0
            else ""
        )
        if comb.dof > 0 and comb.p_value < 1e-3:
            agree += (
                f": the forces disagree, the mean is an average (error scaled by "
                f"sqrt(chi2/dof): {format_value(comb.value, comb.err_scaled)})"
            )
        lines.append(
            f"combined K3/K0 over {comb.n_forces} forces (inverse-variance weights, "
            f"error with the correlations): {format_value(comb.value, comb.err)}"
            f"{agree}"
        )
    sf = result.shared_fit
    if sf is not None:
        from scipy.stats import chi2 as _chi2

        bad = sf.dof > 0 and _chi2.sf(sf.chi2, sf.dof) < 1e-3
        lines.append(
            f"global fit with one K3/K0 for all forces: "
            f"{format_value(sf.K3_over_K0, sf.K3_over_K0_err)}, chi2 = {sf.chi2:.3g} "
            f"/ {sf.dof} dof" + (": rejected, the forces do not share one K3/K0" if bad else "")
        )
    if result.extension_offset_fit_nm is not None:
        d, e = result.extension_offset_fit_nm
        lines.append(f"extension offset fitted with A: {format_value(d, e)} nm (subtracted)")
    elif result.extension_offset_err_nm > 0:
        lines.append(
            f"declared extension offset uncertainty: "
            f"{result.extension_offset_err_nm:g} nm (correlated systematic)"
        )
    A = format_value(result.A_nm, result.A_err)
    lines.append(
        f"A = {A} nm ({'fitted' if result.A_fitted else 'given'}), "
        f"kT = {result.kT:.4g} pN nm, L = {result.length_nm:.6g} nm"
    )
    return "\n".join(lines + notes)


def write_covariance_csv(result: ExtractionResult, path: str | Path) -> Path:
    """Write the full covariance of (theta, rho, K3/K0) over the forces as a labelled CSV."""
    path = Path(path)
    names = [
        f"{q}@{r.force_pN:g}" for r in result.forces for q in ("theta_rad", "rho_nm", "K3_over_K0")
    ]
    R = result.cov_results
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["", *names])
        for name, row in zip(names, R, strict=True):
            w.writerow([name, *(repr(float(v)) for v in row)])
    return path
