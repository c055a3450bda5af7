"""``rodcont extract``: the command-line front end of the DNA analysis.

The main ``rodcont`` CLI registers the sub-command with :func:`add_extract_parser` and
dispatches to :func:`run_extract`; ``python -m rodcont.dna.cli extract ...`` works on
its own.  Bad input gives a one-line message on stderr and exit code 2; a force that
fails gets a ``failed`` row with its reason, the others are extracted, exit code 1.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from .errors import DNAError
from .extract import RESULT_COLUMNS, extract, monte_carlo_uncertainties
from .io import ColumnMap, read_response_files, write_rows_csv
from .linear_regime import DetectionOptions
from .ply import load_phi3
from .report import summary_table, write_covariance_csv
from .units import (
    HELICAL_REPEAT_BP,
    RISE_NM_PER_BP,
    contour_length_nm,
    helical_pitch_nm,
    kT_from_temperature,
)
from .wlc import WLC_MODELS

__all__ = ["add_extract_parser", "run_extract", "main"]

log = logging.getLogger(__name__)
PROG = "rodcont extract"


def _window(text: str) -> tuple[float, float, float]:
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"window {text!r} must be force:nmin:nmax")
    try:
        f, lo, hi = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"window {text!r}: non-numeric field") from None
    if not hi > lo:
        raise argparse.ArgumentTypeError(f"window {text!r}: nmax must exceed nmin")
    return f, lo, hi


def add_extract_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``extract`` sub-command on an argparse ``subparsers`` object."""
    p = subparsers.add_parser(
        "extract",
        help="supercoiling radius and K3/K0 from extension-rotation curves",
        description="Extract the ply angle theta, the effective supercoiling radius rho and "
        "the stiffness ratio K3/K0 from magnetic-tweezer extension-rotation curves "
        "(Neukirch's method). See docs/dna.md.",
    )
    p.add_argument(
        "data",
        nargs="+",
        help="data files or directories (columns force, turns, extension; see "
        "docs/dna.md), or a CALISTO HDF5 file (.h5) with --force-table",
    )
    p.add_argument(
        "--columns",
        metavar="ROLE=NAME,...",
        help="column names and extension unit, e.g. 'force=Force (pN),"
        "turns=rotations,extension=z,unit=um' (default: recognised by name)",
    )
    p.add_argument(
        "--force",
        type=float,
        action="append",
        metavar="F",
        help="force (pN) of a file without a force column; repeat once per file, "
        "in order (default: from a name like ..._0.5pN.csv)",
    )
    p.add_argument(
        "--force-tolerance",
        type=float,
        default=0.02,
        metavar="REL",
        help="row forces within this relative gap are one force (calibration "
        "jitter; default %(default)s)",
    )
    p.add_argument(
        "--force-table",
        metavar="CSV",
        help="HDF5 input: magnet position (mm) to force (pN) table, columns mag_pos_mm, force_pN",
    )
    p.add_argument("--bead", metavar="NAME", help="HDF5 input: bead group (default: first)")
    p.add_argument(
        "--settle-s",
        type=float,
        default=0.5,
        metavar="S",
        help="HDF5 input: seconds dropped after each rotation or magnet step (default %(default)s)",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--contour-length-nm", type=float, metavar="L", help="contour length (nm)")
    g.add_argument("--basepairs", type=float, metavar="N", help="number of base pairs")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument(
        "--persistence-length",
        type=float,
        metavar="A_nm",
        help="bending persistence length A (nm), K0 = A kT",
    )
    g.add_argument(
        "--fit-persistence",
        action="store_true",
        help="fit A to z(0) over the forces with the WLC model of --wlc",
    )
    p.add_argument(
        "--persistence-length-err",
        type=float,
        default=0.0,
        metavar="dA_nm",
        help="uncertainty of a given A, propagated (default 0)",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--kT", type=float, metavar="KT", help="thermal energy (pN nm)")
    g.add_argument("--temperature-K", type=float, metavar="T", help="temperature (K), kT = kB T")
    p.add_argument(
        "--wlc",
        choices=WLC_MODELS,
        default="marko-siggia",
        help="WLC relation for --fit-persistence (default marko-siggia)",
    )
    p.add_argument(
        "--phi",
        default="paper",
        metavar="paper|uniform-ply|FILE",
        help="ply relation phi3(theta): the paper's 1.65805 theta^4, the closed "
        "form of the uniform ply (uniform-ply), or a CSV table theta,phi "
        "(default paper)",
    )
    p.add_argument(
        "--window",
        type=_window,
        action="append",
        default=[],
        metavar="F:NMIN:NMAX",
        help="manual linear-regime window in turns for force F "
        "(repeatable); other forces are automatic",
    )
    p.add_argument(
        "--helical-repeat-bp",
        type=float,
        default=HELICAL_REPEAT_BP,
        help="bp per helical turn h (default 10.5)",
    )
    p.add_argument(
        "--rise-nm", type=float, default=RISE_NM_PER_BP, help="rise per bp (nm, default 0.34)"
    )
    p.add_argument(
        "--min-window-points",
        type=int,
        default=DetectionOptions.min_points,
        help="smallest automatic window (default %(default)s)",
    )
    p.add_argument(
        "--drop-nan-rows",
        action="store_true",
        help="drop rows with NaN (they are reported) instead of failing",
    )
    p.add_argument(
        "--monte-carlo",
        type=int,
        default=0,
        metavar="N",
        help="also estimate the uncertainties from N Monte Carlo samples",
    )
    p.add_argument(
        "--centre",
        default="fit",
        metavar="fit|none|N",
        help="hat centre: fitted to the top (default), the encoder zero (none), or "
        "given in turns; turns are measured from it",
    )
    p.add_argument(
        "--top-half-width",
        type=float,
        metavar="TURNS",
        help="half-width of the top window for z(0) (default: half the first buckling estimate)",
    )
    p.add_argument(
        "--extension-offset-err",
        type=float,
        default=0.0,
        metavar="NM",
        help="uncertainty of an extension offset common to all curves (bead-height "
        "reference; add half of a drift over up/down sweeps), propagated as a "
        "correlated systematic (default 0)",
    )
    p.add_argument(
        "--fit-extension-offset",
        action="store_true",
        help="with --fit-persistence: fit a common extension offset together with A "
        "(>= 3 forces; assumes the WLC model is exact) and subtract it",
    )
    p.add_argument(
        "--by-sweep",
        action="store_true",
        help="also extract the up and down sweeps apart (sweep column) and write "
        "their difference to sweeps.csv",
    )
    p.add_argument("--no-plot", action="store_true", help="do not write the figure")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    v = p.add_mutually_exclusive_group()
    v.add_argument("-v", "--verbose", action="store_true", help="log progress")
    v.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="print nothing but errors (the exit code still tells)",
    )
    p.set_defaults(func=run_extract)
    return p


def _centre(text: str):
    if text in ("fit", "none"):
        return text
    try:
        return float(text)
    except ValueError:
        raise DNAError(f"--centre {text!r}: expected fit, none or a number of turns") from None


def _windows(items) -> dict[float, tuple[float, float]]:
    windows: dict[float, tuple[float, float]] = {}
    for f, lo, hi in items:
        for g in windows:
            if abs(g - f) <= 1e-6 * max(abs(f), 1.0):
                raise DNAError(
                    f"--window given twice for force {f:g} pN "
                    f"({g:g}:{windows[g][0]:g}:{windows[g][1]:g} and "
                    f"{f:g}:{lo:g}:{hi:g}); give one window per force"
                )
        windows[f] = (lo, hi)
    return windows


def _set_verbosity(args) -> None:
    level = (
        logging.INFO
        if getattr(args, "verbose", False)
        else logging.ERROR
        if getattr(args, "quiet", False)
        else logging.WARNING
    )
    logging.getLogger("rodcont.dna").setLevel(level)
    if getattr(args, "verbose", False) and not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")


def _read_data(args):
    if len(args.data) == 1 and Path(args.data[0]).suffix.lower() in (".h5", ".hdf5"):
        from .hdf5 import read_calisto_h5

        if not args.force_table:
            raise DNAError("an HDF5 input needs --force-table (magnet position -> force)")
        return read_calisto_h5(
            args.data[0],
            force_table=args.force_table,
            bead=args.bead,
            settle_s=args.settle_s,
            force_rel_tol=args.force_tolerance,
        )
    cmap = ColumnMap.parse(args.columns) if args.columns else None
    return read_response_files(
        args.data,
        columns=cmap,
        forces=args.force,
        drop_nan_rows=args.drop_nan_rows,
        force_rel_tol=args.force_tolerance,
    )


def run_extract(args: argparse.Namespace) -> int:
    """Run the extraction described by parsed ``args``; returns the exit code.

    0: every force extracted (ok or warning); 1: at least one force failed (the table
    is written, the failed rows say why); 2: bad input, nothing extracted.
    """
    _set_verbosity(args)
    try:
        kT = args.kT if args.kT is not None else kT_from_temperature(args.temperature_K)
        if not (kT > 0):
            raise DNAError(f"--kT must be positive, got {kT:g}")
        L = contour_length_nm(
            length_nm=args.contour_length_nm, basepairs=args.basepairs, rise_nm=args.rise_nm
        )
        H = helical_pitch_nm(args.helical_repeat_bp, args.rise_nm)
        phi = load_phi3(args.phi)
        if args.min_window_points < 3:
            raise DNAError("--min-window-points must be at least 3")
        windows = _windows(args.window)
        centre = _centre(args.centre)
        data = _read_data(args)
        res = extract(
            data,
            length_nm=L,
            kT=kT,
            A_nm=None if args.fit_persistence else args.persistence_length,
            A_err=args.persistence_length_err,
            fit_persistence=args.fit_persistence,
            wlc_model=args.wlc,
            pitch_nm=H,
            phi3=phi,
            windows=windows,
            options=DetectionOptions(min_points=args.min_window_points),
            centre=centre,
            top_half_width=args.top_half_width,
            extension_offset_err_nm=args.extension_offset_err,
            fit_extension_offset=args.fit_extension_offset,
        )
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        rows = res.rows()
        cols = list(RESULT_COLUMNS)
        if args.monte_carlo > 0:
            mc = monte_carlo_uncertainties(res, n_samples=args.monte_carlo, seed=0)
            for r, s in zip(rows, mc, strict=True):
                r["theta_rad_err_mc"], r["rho_nm_err_mc"], r["K3_over_K0_err_mc"] = map(float, s)
            cols += ["theta_rad_err_mc", "rho_nm_err_mc", "K3_over_K0_err_mc"]
        csv_path = write_rows_csv(rows, out / "extraction.csv", cols)
        write_covariance_csv(res, out / "covariance.csv")
        if args.by_sweep:
            from .sweeps import SWEEP_COLUMNS, extract_by_sweep, sweep_difference_rows

            parts = extract_by_sweep(
                data,
                length_nm=L,
                kT=kT,
                A_nm=None if args.fit_persistence else args.persistence_length,
                A_err=args.persistence_length_err,
                fit_persistence=args.fit_persistence,
                wlc_model=args.wlc,
                pitch_nm=H,
                phi3=phi,
                options=DetectionOptions(min_points=args.min_window_points),
                centre=centre,
                top_half_width=args.top_half_width,
            )
            write_rows_csv(sweep_difference_rows(parts), out / "sweeps.csv", SWEEP_COLUMNS)
        if not args.no_plot:
            from .plotting import plot_extraction

            plot_extraction(
                res, out / "extraction.png", sweeps=getattr(data, "sweeps", None) or None
            )
    except (DNAError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    log.info("wrote %s", csv_path)
    n_failed = sum(r.status == "failed" for r in res.forces)
    for r in res.forces:
        if r.status == "failed":
            print(f"{PROG}: f = {r.force_pN:g} pN failed: {r.status_reason}", file=sys.stderr)
    if not args.quiet:
        print(summary_table(res))
        print(
            f"{PROG}: {len(rows)} forces ({n_failed} failed), A = {res.A_nm:.4g} nm, "
            f"kT = {kT:.4g} pN nm -> {csv_path}"
        )
    return 1 if n_failed else 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m rodcont.dna.cli extract ...``."""
    parser = argparse.ArgumentParser(prog="rodcont")
    sub = parser.add_subparsers(dest="command", required=True)
    add_extract_parser(sub)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its one-line usage error
        return int(exc.code) if isinstance(exc.code, int) else 2
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
