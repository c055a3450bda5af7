"""Figure of an extraction: the curves in lab units with their fits, residuals, and the
extracted theta, rho, K3/K0 against force."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .extract import ExtractionResult

__all__ = ["plot_extraction"]


def plot_extraction(result: ExtractionResult, path: str | Path, sweeps=None) -> Path:
    """Save a six-panel PNG (matplotlib Agg backend).

    Top left: extension (nm) against turns from the hat centre for every force, the
    fitted window (solid black, its edges as ticks), its extrapolation to the centre
    (dashed), the top fit and z(0) (dotted), failed forces in grey; up and down sweeps
    as different markers when ``sweeps`` (``{force: labels}``) is given.  Top middle:
    residuals of every window (nm).  Top right: theta against force.  Bottom: rho and
    K3/K0 against force with 1-sigma bars, the combined K3/K0 and its band (errors of
    different forces are correlated through A and the extension offset: the band's
    error uses that covariance); the correlation matrix of K3/K0 over the forces.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    L = result.length_nm
    fig, ax = plt.subplots(2, 3, figsize=(16, 9))
    cmap = plt.get_cmap("viridis")
    nf = len(result.forces)
    for i, (a, r) in enumerate(zip(result.analyses, result.forces, strict=True)):
        if a is None:
            continue
        col = "0.6" if r.status == "failed" else cmap(i / max(nf - 1, 1))
        n = a.centred_turns
        lab = f"{r.force_pN:g} pN" + (" (failed)" if r.status == "failed" else "")
        sw = None if sweeps is None else sweeps.get(r.force_pN)
        if sw is not None and len(sw) == n.size:
            down = np.asarray(sw) == "down"
            ax[0, 0].plot(n[~down], a.z[~down] * L, ".", ms=2.5, color=col, label=lab)
            ax[0, 0].plot(n[down], a.z[down] * L, "x", ms=2.5, color=col, alpha=0.6)
        else:
            ax[0, 0].plot(n, a.z * L, ".", ms=2.5, color=col, label=lab)
        fit = a.fit
        xw = np.array([fit.x_min, fit.x_max])
        ax[0, 0].plot(xw, (fit.intercept + fit.slope * xw) * L, "-", color="k", lw=1.2)
        ax[0, 0].plot(xw, (fit.intercept + fit.slope * xw) * L, "|", color="k", ms=12)
        xe = np.array([0.0, fit.x_min])
        ax[0, 0].plot(xe, (fit.intercept + fit.slope * xe) * L, "--", color="k", lw=0.7)
        if a.top is not None:
            u = np.linspace(a.top.turns_min, a.top.turns_max, 50)
            zt, _ = a.top.predict(u)
            ax[0, 0].plot(u - a.centre_turns, zt * L, ":", color="r", lw=1.2)
        idx = fit.indices
        res = (a.z[idx] - (fit.intercept + fit.slope * n[idx])) * L
        ax[0, 1].plot(n[idx], res, ".", ms=2.5, color=col, label=lab)
    ax[0, 0].set_xlabel("turns from the hat centre")
    ax[0, 0].set_ylabel("extension (nm)")
    ax[0, 0].set_title("data, line fits (window edges |), top fits (red dotted)")
    ax[0, 0].legend(fontsize=7, ncol=2)
    ax[0, 1].axhline(0, color="k", lw=0.7)
    ax[0, 1].set_xlabel("turns from the hat centre")
    ax[0, 1].set_ylabel("window residual (nm)")
    ax[0, 1].set_title("residuals of the line fits")
    ok = [r for r in result.forces if r.ok]
    f = np.array([r.force_pN for r in ok])
    panels = (
        (ax[0, 2], "theta_rad", r"$\theta$ (rad)", "ply angle"),
        (ax[1, 0], "rho_nm", r"$\rho$ (nm)", "effective supercoiling radius"),
        (
            ax[1, 1],
            "K3_over_K0",
            r"$K_3/K_0$",
            f"stiffness ratio (A = {result.A_nm:.3g} nm, kT = {result.kT:.4g} pN nm)",
        ),
    )
    for axis, key, ylab, title in panels:
        y = np.array([getattr(r, key) for r in ok])
        e = np.array([getattr(r, key + "_err") for r in ok])
        axis.errorbar(f, y, yerr=e, fmt="o-", capsize=3)
        axis.set_xlabel("force (pN)")
        axis.set_ylabel(ylab)
        axis.set_title(title)
    comb = result.combined_K3_over_K0
    if comb is not None and comb.n_forces > 0 and f.size:
        ax[1, 1].axhspan(
            comb.value - comb.err,
            comb.value + comb.err,
            color="C1",
            alpha=0.25,
            label=f"combined {comb.value:.3f} ± {comb.err:.3f} (correlated)",
        )
        ax[1, 1].axhline(comb.value, color="C1")
        ax[1, 1].legend(fontsize=8)
    R = result.cov_results
    if R is not None and f.size:
        k = [3 * i + 2 for i, r in enumerate(result.forces) if r.ok]
        C = R[np.ix_(k, k)]
        d = np.sqrt(np.diag(C))
        im = ax[1, 2].imshow(C / np.outer(d, d), vmin=-1, vmax=1, cmap="RdBu_r")
        ax[1, 2].set_xticks(range(f.size), [f"{v:g}" for v in f], fontsize=7)
        ax[1, 2].set_yticks(range(f.size), [f"{v:g}" for v in f], fontsize=7)
        fig.colorbar(im, ax=ax[1, 2])
    ax[1, 2].set_title("correlation of K3/K0 between forces (pN)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
