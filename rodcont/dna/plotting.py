"""Figure of an extraction: data with fitted lines, and rho, K3/K0 against force."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .extract import ExtractionResult

__all__ = ["plot_extraction"]


def plot_extraction(result: ExtractionResult, path: str | Path) -> Path:
    """Save a three-panel PNG (matplotlib Agg backend).

    Left: ``z`` against ``sigma`` for every force, the fitted window (solid black) and
    its extrapolation to ``sigma = 0`` (dashed).  Middle and right: rho and K3/K0 against
    force with one-standard-deviation error bars.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.5))
    cmap = plt.get_cmap("viridis")
    nf = len(result.forces)
    for i, (a, r) in enumerate(zip(result.analyses, result.forces, strict=True)):
        if a is None:
            continue
        col = cmap(i / max(nf - 1, 1))
        sig = a.centred_turns / a.lk0
        ax[0].plot(sig, a.z, ".", ms=3, color=col, alpha=0.5, label=f"{r.force_pN:g} pN")
        s_win = np.linspace(r.window_turns_min, r.window_turns_max, 2) / a.lk0
        ax[0].plot(s_win, r.intercept + r.slope * s_win, "-", color="k", lw=1.2)
        s_ext = np.array([0.0, r.window_turns_min / a.lk0])
        ax[0].plot(s_ext, r.intercept + r.slope * s_ext, "--", color="k", lw=0.7)
    ax[0].set_xlabel(r"$\sigma = \Delta Lk / Lk_0$")
    ax[0].set_ylabel(r"$z = Z/L$")
    ax[0].set_title("data and linear-regime fits")
    ax[0].legend(fontsize=7, ncol=2)
    f = np.array([r.force_pN for r in result.forces])
    for k, (key, lab) in enumerate((("rho_nm", r"$\rho$ (nm)"), ("K3_over_K0", r"$K_3/K_0$"))):
        y = np.array([getattr(r, key) for r in result.forces])
        e = np.array([getattr(r, key + "_err") for r in result.forces])
        ax[k + 1].errorbar(f, y, yerr=e, fmt="o-", capsize=3)
        ax[k + 1].set_xlabel("force (pN)")
        ax[k + 1].set_ylabel(lab)
    ax[1].set_title("effective supercoiling radius")
    ax[2].set_title(f"stiffness ratio (A = {result.A_nm:.3g} nm, kT = {result.kT:.4g} pN nm)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
