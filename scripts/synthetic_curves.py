#!/usr/bin/env python
"""Generate synthetic magnetic-tweezer response curves (CSV: force_pN,turns,extension_nm).

Thin wrapper around :mod:`rodcont.dna.synthetic`.  Examples::

    python scripts/synthetic_curves.py --curve 0.25:0.427:6.85:1.88 --curve 1.1:0.488:4.26:1.86 \
        --A 51 --kT 4.173 --basepairs 48000 --noise-nm 30 --seed 1 --out curves.csv
    python scripts/synthetic_curves.py --table 1 --out table1.csv      # the paper's Table 1

``--curve F:THETA:RHO:K3K0`` (RHO may be ``auto``: rho from the ply relation).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rodcont.dna.errors import DNAError  # noqa: E402
from rodcont.dna.paper import TABLE1, TABLE2, self_consistent_kT  # noqa: E402
from rodcont.dna.synthetic import CurveSpec, generate_curves, write_response_csv  # noqa: E402
from rodcont.dna.units import contour_length_nm, helical_pitch_nm, kT_from_temperature  # noqa: E402


def _curve(text: str) -> CurveSpec:
    parts = text.split(":")
    if len(parts) != 4:
        raise argparse.ArgumentTypeError(f"--curve {text!r} must be F:THETA:RHO:K3K0")
    try:
        f, th, k = float(parts[0]), float(parts[1]), float(parts[3])
        rho = None if parts[2].strip().lower() == "auto" else float(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"--curve {text!r}: non-numeric field") from None
    return CurveSpec(force_pN=f, theta_rad=th, rho_nm=rho, K3_over_K0=k)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--curve", type=_curve, action="append", help="F:THETA:RHO:K3K0 (repeat)")
    src.add_argument(
        "--table",
        choices=("1", "2"),
        help="use the paper's Table 1 or 2 "
        "(with its A, length and self-consistent kT unless given)",
    )
    p.add_argument("--A", type=float, help="persistence length (nm)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--kT", type=float, help="thermal energy (pN nm)")
    g.add_argument("--temperature-K", type=float, help="temperature (K)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--contour-length-nm", type=float)
    g.add_argument("--basepairs", type=float)
    p.add_argument("--helical-repeat-bp", type=float, default=10.5)
    p.add_argument("--rise-nm", type=float, default=0.34)
    p.add_argument("--wlc", choices=("marko-siggia", "asymptote"), default="marko-siggia")
    p.add_argument("--n-points", type=int, default=61, help="points at n >= 0 per force")
    p.add_argument("--turn-step", type=float, help="fixed turn spacing instead of --n-points")
    p.add_argument(
        "--transition-fraction",
        type=float,
        default=0.3,
        help="transition half-width / buckling sigma",
    )
    p.add_argument("--negative-side", choices=("mirror", "plateau", "none"), default="mirror")
    p.add_argument("--noise-nm", type=float, default=0.0)
    p.add_argument("--seed", type=int)
    p.add_argument("--out", required=True, help="output CSV")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    try:
        if args.table:
            tab = TABLE1 if args.table == "1" else TABLE2
            specs = [
                CurveSpec(f, th, k, rho)
                for f, th, rho, k in zip(tab.force, tab.theta, tab.rho, tab.k3k0, strict=True)
            ]
            A = args.A if args.A is not None else tab.A_nm
            bp = args.basepairs if (args.basepairs or args.contour_length_nm) else tab.basepairs
            default_kT = self_consistent_kT(tab).adopted
        else:
            specs, A, bp, default_kT = args.curve, args.A, args.basepairs, None
            if A is None:
                p.error("--A is required with --curve")
        if args.kT is not None:
            kT = args.kT
        elif args.temperature_K is not None:
            kT = kT_from_temperature(args.temperature_K)
        elif default_kT is not None:
            kT = default_kT
        else:
            p.error("--kT or --temperature-K is required with --curve")
        L = contour_length_nm(
            length_nm=args.contour_length_nm,
            basepairs=None if args.contour_length_nm else bp,
            rise_nm=args.rise_nm,
        )
        curves = generate_curves(
            specs,
            A_nm=A,
            kT=kT,
            length_nm=L,
            pitch_nm=helical_pitch_nm(args.helical_repeat_bp, args.rise_nm),
            wlc_model=args.wlc,
            n_points=args.n_points,
            turn_step=args.turn_step,
            transition_fraction=args.transition_fraction,
            negative_side=args.negative_side,
            noise_nm=args.noise_nm,
            seed=args.seed,
        )
        write_response_csv(curves, args.out)
    except DNAError as exc:
        print(f"synthetic_curves: error: {exc}", file=sys.stderr)
        return 2
    print(
        f"wrote {len(curves)} curves to {args.out} (A = {A:g} nm, kT = {kT:.4g} pN nm, "
        f"L = {L:g} nm)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
