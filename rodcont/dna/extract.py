"""From response curves to (theta, rho, K3/K0): the inversion of the paper's last part.

Per force ``f`` (paper notation, ``sigma = n / Lk0``, ``z = Z / L``, ``K0 = A kT``):

* ``z(0)``: extension at zero turns;
* ``alpha``, ``z_beta``: slope and intercept of the linear regime in the (sigma, z) plane,
  eq. (15): ``z / z0 = 1 + (K0/K3)(1/cos 2theta - 1) - 4 pi rho sigma / (H sin 2theta)``;
* theta: root in (0, pi/4) of the alpha equation (paper eq. (16))
  ``alpha = -(4 pi z0 / (H sin 2theta)) sqrt(K0 phi3(theta) / f)``,
  required to exist and to be unique;
* rho from eq. (7): ``rho = sqrt(K0 phi3(theta) / f)``;
* K3/K0 from the intercept (paper eq. (17)):
  ``K3/K0 = (1/cos 2theta - 1) / (z_beta / z0 - 1)``.

Uncertainties: linearised propagation of the covariance of ``(z0, alpha, z_beta, K0)``
(line-fit covariance, zero-turn scatter, and the persistence-length fit with its
correlation to ``z0`` when A is fitted) through a central-difference Jacobian;
:func:`monte_carlo_uncertainties` gives the sampling check.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from .checks import PlausibilityOptions, check_curve, check_result
from .covariance import CombinedValue, SharedFit, combine, propagate, shared_k3k0_fit
from .errors import DataError, DNAError, ExtractionError, NoLinearRegimeError
from .linear_regime import (
    DetectionOptions,
    LinearFit,
    detect_linear_regime,
    fit_line,
    hinge_breakpoint,
)
from .ply import QUARTER_PI, Phi3, load_phi3, rho_from_theta
from .top import TopFit, fit_top
from .units import helical_pitch_nm, linking_number_relaxed
from .wlc import WLC_MODELS, fit_persistence_length

__all__ = [
    "CurveAnalysis",
    "ForceResult",
    "ExtractionResult",
    "analyse_curve",
    "solve_theta",
    "derive_parameters",
    "extract",
    "monte_carlo_uncertainties",
    "RESULT_COLUMNS",
    "PlausibilityOptions",
]

log = logging.getLogger(__name__)


#: Columns of ``extraction.csv`` in order.
RESULT_COLUMNS = (
    "force_pN",
    "status",
    "z0",
    "slope",
    "intercept",
    "theta_rad",
    "rho_nm",
    "K3_over_K0",
    "z0_err",
    "slope_err",
    "intercept_err",
    "theta_rad_err",
    "rho_nm_err",
    "K3_over_K0_err",
    "slope_intercept_corr",
    "slope_nm_per_turn",
    "slope_nm_per_turn_err",
    "buckling_turns",
    "buckling_turns_err",
    "hat_centre_turns",
    "hat_centre_turns_err",
    "z0_npoints",
    "window_turns_min",
    "window_turns_max",
    "window_npoints",
    "window_auto",
    "A_nm",
    "A_nm_err",
    "kT_pN_nm",
    "C_nm",
    "C_nm_err",
    "status_reason",
    "z0_method",
)


@dataclass(frozen=True)
class CurveAnalysis:
    """Fits of one curve that do not need K0: z(0), the hat centre and the linear regime.

    ``alpha`` and ``z_beta`` are in the (sigma, z) plane with sigma measured from the hat
    centre; ``fit`` is the line in (centred turns, z) with the window in centred turns;
    ``turns`` are the input turns (NaN rows removed) and ``turns - centre_turns`` the
    centred ones.
    """

    force_pN: float
    z0: float
    z0_err: float
    z0_npoints: int
    fit: LinearFit
    lk0: float
    alpha: float
    z_beta: float
    cov_alpha_beta: np.ndarray
    turns: np.ndarray = field(repr=False)
    z: np.ndarray = field(repr=False)
    top: TopFit | None = None
    cov_z0_beta: float = 0.0
    n_dropped: int = 0

    @property
    def alpha_err(self) -> float:
        return float(math.sqrt(self.cov_alpha_beta[0, 0]))

    @property
    def z_beta_err(self) -> float:
        return float(math.sqrt(self.cov_alpha_beta[1, 1]))

    @property
    def centre_turns(self) -> float:
        return self.top.centre_turns if self.top is not None else 0.0

    @property
    def centred_turns(self) -> np.ndarray:
        return self.turns - self.centre_turns


@dataclass(frozen=True)
class ForceResult:
    """Extraction at one force (values and standard uncertainties) and its status.

    ``status`` is ``"ok"``, ``"warning"`` (values given, ``status_reason`` says what is
    doubtful) or ``"failed"`` (values NaN, ``status_reason`` says why); see
    :mod:`rodcont.dna.checks`.  Turns (window, buckling) are measured from the hat
    centre ``hat_centre_turns`` (input turns).
    """

    force_pN: float
    z0: float
    z0_err: float
    slope: float
    slope_err: float
    intercept: float
    intercept_err: float
    slope_intercept_corr: float
    theta_rad: float
    theta_rad_err: float
    rho_nm: float
    rho_nm_err: float
    K3_over_K0: float
    K3_over_K0_err: float
    window_turns_min: float
    window_turns_max: float
    window_npoints: int
    window_auto: bool
    cov_params: np.ndarray = field(repr=False)
    jacobian: np.ndarray = field(repr=False)
    status: str = "ok"
    status_reason: str = ""
    slope_nm_per_turn: float = float("nan")
    slope_nm_per_turn_err: float = float("nan")
    buckling_turns: float = float("nan")
    buckling_turns_err: float = float("nan")
    hat_centre_turns: float = float("nan")
    hat_centre_turns_err: float = float("nan")
    z0_npoints: int = 0
    z0_method: str = ""

    @property
    def ok(self) -> bool:
        """True unless the force failed."""
        return self.status != "failed"

    @classmethod
    def failed(
        cls, force_pN: float, reason: str, analysis: CurveAnalysis | None = None
    ) -> ForceResult:
        """A failed row: NaN values, the reason, and what is known of the curve."""
        nan = float("nan")
        kw = {
            k: nan
            for k in (
                "z0",
                "z0_err",
                "slope",
                "slope_err",
                "intercept",
                "intercept_err",
                "slope_intercept_corr",
                "theta_rad",
                "theta_rad_err",
                "rho_nm",
                "rho_nm_err",
                "K3_over_K0",
                "K3_over_K0_err",
                "window_turns_min",
                "window_turns_max",
            )
        }
        kw.update(window_npoints=0, window_auto=False)
        if analysis is not None:
            kw.update(
                z0=analysis.z0,
                z0_err=analysis.z0_err,
                z0_npoints=analysis.z0_npoints,
                z0_method=analysis.top.method if analysis.top else "",
                hat_centre_turns=analysis.centre_turns,
                hat_centre_turns_err=analysis.top.centre_err if analysis.top else nan,
                window_turns_min=analysis.fit.x_min,
                window_turns_max=analysis.fit.x_max,
                window_npoints=analysis.fit.n_points,
                window_auto=analysis.fit.automatic,
                slope=analysis.alpha,
                intercept=analysis.z_beta,
            )
        return cls(
            force_pN=float(force_pN),
            cov_params=np.full((4, 4), nan),
            jacobian=np.full((3, 4), nan),
            status="failed",
            status_reason=reason,
            **kw,
        )


@dataclass
class ExtractionResult:
    """Whole-dataset extraction: one :class:`ForceResult` per force, in force order.

    ``analyses`` holds the curve fits of the forces that got that far (None for a force
    that failed before).  ``cov_results`` is the full ``3m x 3m`` covariance of
    ``(theta, rho, K3/K0)`` over the forces (correlated through a fitted A and the
    extension offset; NaN for failed forces); ``combined_K3_over_K0`` the
    inverse-variance weighted mean over the forces that did not fail, its error with
    that covariance; ``shared_fit`` the global fit with one K3/K0 for all those forces
    (:func:`rodcont.dna.covariance.shared_k3k0_fit`).  ``A_err`` includes the offset
    term.  :meth:`rows` gives the table written to ``extraction.csv``, :meth:`table` the
    same as a numpy structured array.
    """

    forces: list[ForceResult]
    analyses: list[CurveAnalysis | None]
    A_nm: float
    A_err: float
    A_fitted: bool
    kT: float
    length_nm: float
    pitch_nm: float
    phi3_name: str
    wlc_model: str
    phi3: Phi3 = field(repr=False, default=None)
    cov_results: np.ndarray = field(repr=False, default=None)
    combined_K3_over_K0: CombinedValue | None = None
    extension_offset_err_nm: float = 0.0
    extension_offset_fit_nm: tuple[float, float] | None = None
    shared_fit: SharedFit | None = None

    @property
    def any_failed(self) -> bool:
        return any(r.status == "failed" for r in self.forces)

    def rows(self) -> list[dict]:
        """One dict per force with the :data:`RESULT_COLUMNS` keys."""
        out = []
        for r in self.forces:
            C = r.K3_over_K0 * self.A_nm
            C_err = math.hypot(r.K3_over_K0_err * self.A_nm, r.K3_over_K0 * self.A_err)
            d = {k: getattr(r, k) for k in RESULT_COLUMNS if hasattr(r, k)}
            d.update(A_nm=self.A_nm, A_nm_err=self.A_err, kT_pN_nm=self.kT, C_nm=C, C_nm_err=C_err)
            out.append({k: d[k] for k in RESULT_COLUMNS})
        return out

    def table(self) -> np.ndarray:
        """The rows as a numpy structured array (strings as unicode fields)."""
        rows = self.rows()
        dtype = []
        for k in RESULT_COLUMNS:
            v = rows[0][k] if rows else 0.0
            if isinstance(v, str):
                dtype.append((k, f"U{max(1, max(len(r[k]) for r in rows))}"))
            elif isinstance(v, bool | np.bool_):
                dtype.append((k, bool))
            elif isinstance(v, int | np.integer):
                dtype.append((k, int))
            else:
                dtype.append((k, float))
        return np.array([tuple(r[k] for k in RESULT_COLUMNS) for r in rows], dtype=dtype)


def analyse_curve(
    force_pN: float,
    turns,
    z,
    lk0: float,
    *,
    window: tuple[float, float] | None = None,
    options: DetectionOptions | None = None,
    centre="fit",
    top_half_width: float | None = None,
    top_fraction: float = 0.5,
) -> CurveAnalysis:
    """z(0), the hat centre and the linear-regime fit of one curve.

    Parameters
    ----------
    force_pN : float
        Force of the curve (for messages).
    turns, z : array_like
        Turns and relative extension of the curve's points, in any order; repeated turns
        are welcome; pairs with a NaN are dropped (and counted).
    lk0 : float
        Relaxed linking number ``L / H`` (converts turns to sigma).
    window : (float, float), optional
        Manual window ``(n_min, n_max)`` in the input's turns, inclusive; automatic
        detection (on the centred turns) if None.
    options : DetectionOptions, optional
        Thresholds of the automatic detection.
    centre : {"fit", "none"} or float
        Hat centre: fitted to the top, the encoder zero, or given (see
        :func:`rodcont.dna.top.fit_top`).
    top_half_width : float, optional
        Half-width (turns) of the top window for z(0); by default ``top_fraction`` times
        the breakpoint of a plateau + line fit of the positive side.
    top_fraction : float
        See ``top_half_width``.
    """
    label = f"f = {force_pN:g} pN"
    n_in = np.asarray(turns, dtype=float)
    z_in = np.asarray(z, dtype=float)
    if n_in.shape != z_in.shape:
        raise DataError(
            f"{label}: turns and extension have different lengths ({n_in.size} and {z_in.size})"
        )
    good = np.isfinite(n_in) & np.isfinite(z_in)
    n_dropped = int(n_in.size - np.count_nonzero(good))
    if n_dropped:
        log.info("%s: %d point(s) with NaN ignored", label, n_dropped)
    n, zz = n_in[good], z_in[good]
    opt = options or DetectionOptions()
    hw = top_half_width
    if hw is None:
        xb = hinge_breakpoint(n, zz, opt.min_points)
        if xb is None:
            raise NoLinearRegimeError(
                f"no linear regime ({label}): the extension does not decrease with positive "
                f"turns, so neither the top nor the plectonemic line can be located"
            )
        hw = top_fraction * xb
    top = fit_top(n, zz, half_width=hw, centre=centre, label=label)
    nc = n - top.centre_turns
    if window is None:
        fit = detect_linear_regime(nc, zz, opt, label=label)
    else:
        lo, hi = float(window[0]), float(window[1])
        if not hi > lo:
            raise DataError(f"{label}: manual window [{lo:g}, {hi:g}] turns is empty")
        sel = np.flatnonzero((n >= lo) & (n <= hi))
        if sel.size < 3:
            raise DataError(
                f"{label}: manual window [{lo:g}, {hi:g}] turns holds {sel.size} points, need 3"
            )
        fit = fit_line(nc[sel], zz[sel], automatic=False, indices=sel)
        log.info(
            "linear regime (%s): manual window [%g, %g] turns, %d points", label, lo, hi, sel.size
        )
    alpha = fit.slope * lk0
    z_beta = fit.intercept
    J = np.diag([lk0, 1.0])
    cov = J @ fit.cov @ J.T
    # the intercept is taken at the fitted centre: it moves by slope x (centre error)
    cov[1, 1] += fit.slope**2 * top.centre_err**2
    cov_z0_beta = fit.slope * top.cov_z0_centre
    return CurveAnalysis(
        force_pN=float(force_pN),
        z0=top.z0,
        z0_err=top.z0_err,
        z0_npoints=top.n_points,
        fit=fit,
        lk0=lk0,
        alpha=float(alpha),
        z_beta=float(z_beta),
        cov_alpha_beta=cov,
        turns=n,
        z=zz,
        top=top,
        cov_z0_beta=float(cov_z0_beta),
        n_dropped=n_dropped,
    )


def _alpha_model(theta, z0, K0, force, pitch, phi3):
    return 4.0 * math.pi * z0 * np.sqrt(K0 * phi3(theta) / force) / (pitch * np.sin(2.0 * theta))


def solve_theta(
    alpha: float,
    z0: float,
    K0: float,
    force_pN: float,
    pitch_nm: float,
    phi3: Phi3 | None = None,
    n_grid: int = 4001,
) -> float:
    """Ply angle theta from the alpha equation, with existence and uniqueness check.

    Solves ``|alpha| = (4 pi z0 / (H sin 2theta)) sqrt(K0 phi3(theta) / f)`` on
    ``(0, pi/4)`` intersected with the domain of ``phi3``: the residual is scanned on a
    grid of ``n_grid`` points, every sign change is counted, and the single bracketed
    root is polished with Brent's method.

    Raises
    ------
    ExtractionError
        If ``alpha >= 0``, if there is no root, or if there are several.
    """
    phi3 = load_phi3(phi3)
    label = f"f = {force_pN:g} pN"
    if not (np.isfinite(alpha) and alpha < 0):
        raise ExtractionError(
            f"{label}: slope alpha = {alpha:.4g} is not negative; the extension must decrease "
            f"with positive supercoiling"
        )
    if not (z0 > 0 and K0 > 0 and force_pN > 0):
        raise ExtractionError(f"{label}: need z0 > 0, K0 > 0, f > 0 (got {z0}, {K0}, {force_pN})")
    a = -alpha
    lo = max(phi3.domain[0], 0.0)
    hi = min(phi3.domain[1], QUARTER_PI)
    eps = 1e-12
    grid = np.linspace(lo + eps if lo <= 0 else lo, hi - eps if hi >= QUARTER_PI else hi, n_grid)
    with np.errstate(invalid="ignore", divide="ignore"):
        g = _alpha_model(grid, z0, K0, force_pN, pitch_nm, phi3) - a
    good = np.isfinite(g)
    if not np.any(good):
        raise ExtractionError(f"{label}: phi3 is undefined on ({lo:g}, {hi:g}) rad")
    sg = np.sign(g)
    changes = np.flatnonzero(good[:-1] & good[1:] & (sg[:-1] * sg[1:] <= 0) & (sg[:-1] != 0))
    if changes.size == 0:
        gmin, gmax = float(np.nanmin(g + a)), float(np.nanmax(g + a))
        raise ExtractionError(
            f"{label}: the alpha equation has no root theta in ({lo:.4g}, {hi:.4g}) rad: "
            f"|alpha| = {a:.4g} but the model gives |alpha| in [{gmin:.4g}, {gmax:.4g}] "
            f"(check the slope, z0, K0 = A kT and the force)"
        )
    if changes.size > 1:
        roots = ", ".join(f"{grid[i]:.4g}" for i in changes[:6])
        raise ExtractionError(
            f"{label}: the alpha equation has {changes.size} roots theta in "
            f"({lo:.4g}, {hi:.4g}) rad (near {roots}); phi3 does not determine theta uniquely"
        )
    i = int(changes[0])

    def fun(t):
        return float(_alpha_model(t, z0, K0, force_pN, pitch_nm, phi3)) - a

    if g[i] == 0.0:
        return float(grid[i])
    return float(
        brentq(fun, grid[i], grid[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    )


def derive_parameters(
    z0: float,
    alpha: float,
    z_beta: float,
    K0: float,
    force_pN: float,
    pitch_nm: float,
    phi3: Phi3 | None = None,
) -> tuple[float, float, float]:
    """``(theta, rho, K3/K0)`` from ``z0``, slope ``alpha`` and intercept ``z_beta``.

    Raises
    ------
    ExtractionError
        No unique theta (see :func:`solve_theta`), or ``z_beta <= z0`` (K3/K0 would be
        negative or infinite).
    """
    phi3 = load_phi3(phi3)
    theta = solve_theta(alpha, z0, K0, force_pN, pitch_nm, phi3)
    rho = float(rho_from_theta(theta, force_pN, K0, phi3))
    excess = z_beta / z0 - 1.0
    if not excess > 0:
        raise ExtractionError(
            f"f = {force_pN:g} pN: intercept z_beta = {z_beta:.5g} is not above z(0) = {z0:.5g}; "
            f"K3/K0 = (1/cos 2theta - 1)/(z_beta/z0 - 1) would be negative or infinite"
        )
    k3k0 = (1.0 / math.cos(2.0 * theta) - 1.0) / excess
    return theta, rho, float(k3k0)


def _jacobian(p, force, pitch, phi3):
    p = np.asarray(p, dtype=float)
    J = np.zeros((3, p.size))
    for j in range(p.size):
        h = 1e-6 * max(abs(p[j]), 1e-12)
        pp, pm = p.copy(), p.copy()
        pp[j] += h
        pm[j] -= h
        yp = np.array(derive_parameters(*pp, force, pitch, phi3))
        ym = np.array(derive_parameters(*pm, force, pitch, phi3))
        J[:, j] = (yp - ym) / (2 * h)
    return J


def _as_curves(data) -> list[tuple[float, np.ndarray, np.ndarray]]:
    if hasattr(data, "curves"):
        data = data.curves
    if not isinstance(data, Mapping):
        raise DataError("data must map each force to (turns, extension_nm)")
    return [
        (float(f), np.asarray(v[0], float), np.asarray(v[1], float))
        for f, v in sorted(data.items())
    ]


def _match_windows(windows, forces) -> dict[int, tuple[float, float]]:
    out: dict[int, tuple[float, float]] = {}
    for wf, (lo, hi) in (windows or {}).items():
        hits = [i for i, f in enumerate(forces) if abs(f - float(wf)) <= 1e-6 * max(abs(f), 1)]
        if not hits:
            avail = ", ".join(f"{f:g}" for f in forces)
            raise DataError(
                f"window given for force {float(wf):g} pN, which is not in the data "
                f"(forces: {avail})"
            )
        if hits[0] in out:
            raise DataError(f"two windows given for force {forces[hits[0]]:g} pN; give one")
        out[hits[0]] = (float(lo), float(hi))
    return out


def _reason(force_pN: float, msg: str) -> str:
    """The message without a leading "f = ... pN: " or "(f = ... pN)" (the row has it)."""
    label = f"f = {force_pN:g} pN"
    msg = msg.replace(f" ({label})", "")
    return msg[len(label) + 2 :] if msg.startswith(label + ": ") else msg


def _flip_hint(f, n, z, lk0, options, popt, centre, top_half_width) -> str:
    """A hint when the curve with its turn sign flipped passes the curve checks."""
    try:
        a = analyse_curve(
            f,
            -np.asarray(n, float),
            z,
            lk0,
            options=options,
            centre=centre,
            top_half_width=top_half_width,
        )
    except DNAError:
        return ""
    if check_curve(a, popt)[0]:
        return ""
    return "; with the turn sign flipped the curve passes: is the turn sign flipped?"


def extract(
    data,
    *,
    length_nm: float,
    kT: float,
    A_nm: float | None = None,
    A_err: float = 0.0,
    fit_persistence: bool = False,
    wlc_model: str = "marko-siggia",
    pitch_nm: float | None = None,
    phi3=None,
    windows: Mapping | None = None,
    options: DetectionOptions | None = None,
    centre="fit",
    top_half_width: float | None = None,
    plausibility: PlausibilityOptions | None = None,
    extension_offset_err_nm: float = 0.0,
    fit_extension_offset: bool = False,
) -> ExtractionResult:
    """Run the whole extraction on a dataset; every force gets a row with a status.

    A force whose curve cannot be analysed or inverted, or whose result fails a
    plausibility check (:mod:`rodcont.dna.checks`), becomes a ``failed`` row with the
    reason; the other forces are still extracted.  Bad arguments (kT, L, A, model,
    windows) raise :class:`DNAError`.

    Parameters
    ----------
    data : ResponseData or mapping
        ``{force_pN: (turns, extension_nm)}`` or the result of
        :func:`rodcont.dna.io.read_response_csv`.
    length_nm : float
        Contour length L (nm).
    kT : float
        Thermal energy (pN nm).
    A_nm : float, optional
        Persistence length (nm); required unless ``fit_persistence``.
    A_err : float
        Uncertainty of a given A (nm), propagated into the results.
    fit_persistence : bool
        Fit A to the zero-turn extensions with ``wlc_model`` (forces whose z(0) could be
        measured and is plausible).
    wlc_model : {"marko-siggia", "asymptote"}
        WLC relation used by the persistence fit.
    pitch_nm : float, optional
        Helical pitch H (default 3.57 nm).
    phi3 : spec, optional
        Ply relation (see :func:`rodcont.dna.ply.load_phi3`).
    windows : mapping, optional
        Manual windows ``{force_pN: (n_min, n_max)}`` in the input's turns.
    options : DetectionOptions, optional
        Automatic detection thresholds.
    centre : {"fit", "none"} or float
        Hat centre (see :func:`rodcont.dna.top.fit_top`).
    top_half_width : float, optional
        Half-width of the top window for z(0) (turns); automatic by default.
    plausibility : PlausibilityOptions, optional
        Thresholds of the checks.
    extension_offset_err_nm : float
        Standard uncertainty (nm) of an extension offset common to all curves (bead
        height reference; include half of a linear drift over up/down sweeps), propagated
        as a fully correlated systematic (see :mod:`rodcont.dna.covariance`).
    fit_extension_offset : bool
        Fit a common extension offset together with A (needs ``fit_persistence`` and at
        least 3 forces with a usable z(0)) and subtract it from every z(0) and z_beta;
        a declared ``extension_offset_err_nm`` is then not propagated (the fit absorbs
        a constant offset).

    Returns
    -------
    ExtractionResult
    """
    H = helical_pitch_nm() if pitch_nm is None else float(pitch_nm)
    phi = load_phi3(phi3)
    popt = plausibility or PlausibilityOptions()
    opt = options or DetectionOptions()
    if not (np.isfinite(kT) and kT > 0):
        raise DNAError(f"kT must be positive, got {kT!r}")
    if not (np.isfinite(length_nm) and length_nm > 0):
        raise DNAError(f"contour length must be positive, got {length_nm!r}")
    if wlc_model not in WLC_MODELS:
        raise DNAError(f"unknown WLC model {wlc_model!r}; choose one of {', '.join(WLC_MODELS)}")
    if fit_persistence == (A_nm is not None):
        raise DNAError("give either a persistence length or fit_persistence=True, not both/neither")
    if not (np.isfinite(extension_offset_err_nm) and extension_offset_err_nm >= 0):
        raise DNAError(
            f"extension offset uncertainty must be >= 0 nm, got {extension_offset_err_nm!r}"
        )
    if fit_extension_offset and not fit_persistence:
        raise DNAError(
            "fitting the extension offset needs fit_persistence (A and the offset "
            "are fitted together to z(0) over the forces)"
        )
    if not fit_persistence and not (np.isfinite(A_nm) and A_nm > 0):
        raise DNAError(f"persistence length must be positive, got {A_nm!r}")
    curves = _as_curves(data)
    forces = [c[0] for c in curves]
    wmap = _match_windows(windows, forces)
    lk0 = linking_number_relaxed(length_nm, H)
    analyses: list[CurveAnalysis | None] = []
    failures: dict[int, str] = {}
    warnings: dict[int, list[str]] = {i: [] for i in range(len(curves))}
    for i, (f, n, ext) in enumerate(curves):
        a = None
        try:
            a = analyse_curve(
                f,
                n,
                ext / length_nm,
                lk0,
                window=wmap.get(i),
                options=opt,
                centre=centre,
                top_half_width=top_half_width,
            )
            fail, warn = check_curve(a, popt)
            warnings[i] += warn
        except DNAError as exc:
            fail = [_reason(f, str(exc))]
        if fail:
            hint = (
                ""
                if i in wmap
                else _flip_hint(f, n, ext / length_nm, lk0, opt, popt, centre, top_half_width)
            )
            failures[i] = "; ".join(fail) + hint
        analyses.append(a)
    # forces whose z(0) is usable (it may be even if the window is not)
    z0_ok = [
        i for i, a in enumerate(analyses) if a is not None and popt.z0_min_failed <= a.z0 <= 1.0
    ]
    dA = np.zeros(len(curves))
    doff = np.zeros(len(curves))
    A_var_extra = float(A_err) ** 2
    offset_z, off_var_extra, offset_fit = 0.0, 0.0, None
    if fit_persistence:
        if not z0_ok:
            raise ExtractionError("no force has a usable z(0): cannot fit the persistence length")
        pf = fit_persistence_length(
            [forces[i] for i in z0_ok],
            [analyses[i].z0 for i in z0_ok],
            kT,
            z0_err=[analyses[i].z0_err for i in z0_ok],
            model=wlc_model,
            fit_offset=fit_extension_offset,
        )
        A = pf.A_nm
        dA[z0_ok] = pf.dA_dz0
        explained = float(sum(dA[i] ** 2 * analyses[i].z0_err ** 2 for i in z0_ok))
        A_var_extra = max(pf.A_err**2 - explained, 0.0)
        if fit_extension_offset:
            offset_z = pf.offset_z
            doff[z0_ok] = pf.doffset_dz0
            explained = float(sum(doff[i] ** 2 * analyses[i].z0_err ** 2 for i in z0_ok))
            off_var_extra = max(pf.offset_err_z**2 - explained, 0.0)
            offset_fit = (offset_z * length_nm, pf.offset_err_z * length_nm)
            if extension_offset_err_nm > 0:
                log.info(
                    "extension offset fitted: the declared offset uncertainty is not propagated"
                )
        if not 10.0 <= A <= 300.0:
            for i in z0_ok:
                warnings[i].append(
                    f"fitted persistence length A = {A:.3g} nm is implausible "
                    f"for DNA (units of the extension?)"
                )
    else:
        A = float(A_nm)
    K0 = A * kT
    derived: dict[int, tuple[float, float, float]] = {}
    jac: dict[int, np.ndarray] = {}
    for i, a in enumerate(analyses):
        if i in failures:
            continue
        try:
            z0c, zbc = a.z0 - offset_z, a.z_beta - offset_z
            derived[i] = derive_parameters(z0c, a.alpha, zbc, K0, a.force_pN, H, phi)
            jac[i] = _jacobian([z0c, a.alpha, zbc, K0], a.force_pN, H, phi)
        except DNAError as exc:
            failures[i] = _reason(forces[i], str(exc))
            derived.pop(i, None)
    cov3 = {}
    for i, a in enumerate(analyses):
        if a is None or (i not in jac and dA[i] == 0.0):
            continue
        c = np.zeros((3, 3))
        c[0, 0] = a.z0_err**2
        c[1:, 1:] = a.cov_alpha_beta
        c[0, 2] = c[2, 0] = a.cov_z0_beta
        cov3[i] = c
    declared = 0.0 if fit_extension_offset else float(extension_offset_err_nm) / length_nm
    joint = propagate(
        cov3,
        jac,
        len(curves),
        dA_dz0=dA,
        A_var_extra=A_var_extra,
        offset_var_z=declared**2,
        kT=kT,
        doff_dz0=doff,
        off_var_extra=off_var_extra,
    )
    results = []
    for i, a in enumerate(analyses):
        f = forces[i]
        if i in failures:
            log.warning("f = %g pN: failed: %s", f, failures[i])
            results.append(ForceResult.failed(f, failures[i], a))
            continue
        theta, rho, k3k0 = derived[i]
        C, J = joint.params[i], jac[i]
        err = np.sqrt(np.clip(np.diag(J @ C @ J.T), 0, None))
        warnings[i] += check_result(theta, rho, k3k0, float(err[2]), popt)
        results.append(_force_row(a, theta, rho, k3k0, err, C, J, length_nm, warnings[i], offset_z))
        log.info(
            "f = %g pN: theta = %.4f +- %.2g rad, rho = %.3f +- %.2g nm, K3/K0 = %.3f +- %.2g",
            a.force_pN,
            theta,
            err[0],
            rho,
            err[1],
            k3k0,
            err[2],
        )
        for w in warnings[i]:
            log.warning("f = %g pN: %s", f, w)
    ok = [i for i, r in enumerate(results) if r.ok]
    k_idx = [3 * i + 2 for i in ok]
    comb = combine([results[i].K3_over_K0 for i in ok], joint.results[np.ix_(k_idx, k_idx)])
    shared = None
    if len(ok) >= 2:
        vals = {
            i: (analyses[i].z0 - offset_z, analyses[i].alpha, analyses[i].z_beta - offset_z)
            for i in ok
        }
        try:
            shared = shared_k3k0_fit(joint, vals, K0, forces, H, phi, comb.value)
        except (ValueError, np.linalg.LinAlgError, DNAError) as exc:
            log.warning("global fit with one K3/K0 failed (do the forces share one?): %s", exc)
    if ok:
        log.info(
            "combined K3/K0 over %d forces: %.4g +- %.2g (chi2 %.3g / %d dof)",
            comb.n_forces,
            comb.value,
            comb.err,
            comb.chi2,
            comb.dof,
        )
    return ExtractionResult(
        forces=results,
        analyses=analyses,
        A_nm=A,
        A_err=math.sqrt(max(joint.A_var, 0.0)),
        A_fitted=bool(fit_persistence),
        kT=float(kT),
        length_nm=float(length_nm),
        pitch_nm=H,
        phi3_name=phi.name,
        wlc_model=wlc_model,
        phi3=phi,
        cov_results=joint.results,
        combined_K3_over_K0=comb,
        extension_offset_err_nm=float(extension_offset_err_nm),
        extension_offset_fit_nm=offset_fit,
        shared_fit=shared,
    )


def _force_row(a: CurveAnalysis, theta, rho, k3k0, err, C, J, length_nm, warnings, offset_z=0.0):
    fit = a.fit
    denom = math.sqrt(fit.cov[0, 0] * fit.cov[1, 1])
    corr = fit.cov[0, 1] / denom if denom > 0 else 0.0
    # buckling where the line meets z(0): n_b = (z_beta - z0) / (-slope per turn)
    s_t = fit.slope
    n_b = (a.z_beta - a.z0) / (-s_t)
    g = np.array([-1.0 / (-s_t), (a.z_beta - a.z0) / s_t**2 / a.lk0, 1.0 / (-s_t)])
    cz = np.array([[C[0, 0], 0.0, C[0, 2]], [0.0, C[1, 1], C[1, 2]], [C[2, 0], C[2, 1], C[2, 2]]])
    cz[0, 1] = cz[1, 0] = C[0, 1]
    n_b_err = math.sqrt(max(float(g @ cz @ g), 0.0))
    return ForceResult(
        force_pN=a.force_pN,
        z0=a.z0 - offset_z,
        z0_err=math.sqrt(C[0, 0]),
        slope=a.alpha,
        slope_err=a.alpha_err,
        intercept=a.z_beta - offset_z,
        intercept_err=math.sqrt(C[2, 2]),
        slope_intercept_corr=float(corr),
        theta_rad=theta,
        theta_rad_err=float(err[0]),
        rho_nm=rho,
        rho_nm_err=float(err[1]),
        K3_over_K0=k3k0,
        K3_over_K0_err=float(err[2]),
        window_turns_min=fit.x_min,
        window_turns_max=fit.x_max,
        window_npoints=fit.n_points,
        window_auto=fit.automatic,
        cov_params=C,
        jacobian=J,
        status="warning" if warnings else "ok",
        status_reason="; ".join(warnings),
        slope_nm_per_turn=s_t * length_nm,
        slope_nm_per_turn_err=fit.slope_err * length_nm,
        buckling_turns=float(n_b),
        buckling_turns_err=n_b_err,
        hat_centre_turns=a.centre_turns,
        hat_centre_turns_err=a.top.centre_err,
        z0_npoints=a.z0_npoints,
        z0_method=a.top.method,
    )


def monte_carlo_uncertainties(
    result: ExtractionResult, n_samples: int = 2000, seed: int | None = 0
) -> np.ndarray:
    """Sampling check of the linearised uncertainties.

    Draws ``(z0, alpha, z_beta, K0)`` from the normal distribution with each force's
    parameter covariance and re-derives ``(theta, rho, K3/K0)``; samples for which the
    inversion fails are discarded (their fraction is logged).  Failed forces give NaN.

    Returns
    -------
    ndarray, shape (n_forces, 3)
        Sample standard deviations of theta, rho and K3/K0.
    """
    rng = np.random.default_rng(seed)
    out = np.full((len(result.forces), 3), np.nan)
    K0 = result.A_nm * result.kT
    for i, r in enumerate(result.forces):
        if not r.ok:
            continue
        mean = np.array([r.z0, r.slope, r.intercept, K0])
        draws = rng.multivariate_normal(mean, r.cov_params, size=n_samples, method="eigh")
        vals, failed = [], 0
        for p in draws:
            try:
                vals.append(derive_parameters(*p, r.force_pN, result.pitch_nm, result.phi3))
            except DNAError:
                failed += 1
        if failed:
            log.warning(
                "f = %g pN: %d of %d Monte Carlo samples could not be inverted",
                r.force_pN,
                failed,
                n_samples,
            )
        out[i] = np.std(np.array(vals), axis=0, ddof=1)
    return out
