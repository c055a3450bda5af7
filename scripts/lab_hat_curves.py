#!/usr/bin/env python
"""Lab-like magnetic-tweezer hat curves, written independently of ``rodcont.dna``.

This generator is the test bench of the extraction (tests/test_dna_lab.py) and a way to
make realistic example files.  It deliberately imports nothing from ``rodcont``: the
Marko-Siggia plateau is solved here with its own root finder, the plectonemic branch is
written from the paper's link balance (eq. (14): twist of the ply (9) plus its writhe
(11) with ``L_ply = L - Z L / Z(0)``, solved for ``Z``), and the ply law
``f rho^2 = A kT 1.65805 theta^4`` (eq. (7)) gives rho.  On top of that it adds what a
real acquisition has and the paper's model has not:

* a rounded top (``Z(0) (1 - c2 u^2 - c4 u^4)``, ``u = n / n_b``) and a rounded corner
  (soft minimum of top and plectonemic line, width ``corner_nm``);
* up and down sweeps with buckling hysteresis (the up sweep stays on the top for
  ``hysteresis_turns`` beyond the crossing, then jumps);
* a denaturing (nearly flat) negative side above ``symmetric_below_pN``;
* optionally the bead reaching the surface (an end plateau at ``surface_nm``);
* Gaussian noise, linear drift over each force's acquisition, a constant extension
  offset (bead-height reference), an encoder zero offset, force-calibration jitter.

Example::

    python scripts/lab_hat_curves.py --out lab.csv --seed 1 --noise-nm 15 --drift-nm 20 \
        --encoder-offset 0.13
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

KB_PN_NM = 1.380649e-2  # k_B in pN nm / K
PHI3_COEFF = 1.65805  # the paper's fit of phi3(theta)
RISE_NM = 0.34
HELICAL_REPEAT_BP = 10.5

#: lambda-DNA rows of the paper's Table 1 (force pN, theta rad, K3/K0)
LAMBDA_ROWS = ((0.25, 0.427, 1.88), (0.44, 0.467, 1.92), (1.1, 0.488, 1.86), (2.95, 0.507, 1.62))


@dataclass
class LabCurve:
    """One force: the recorded points and the truth behind them."""

    force_pN: float
    theta: float
    rho_nm: float
    k3k0: float
    z0: float  # true relative extension at the hat centre
    slope_nm_per_turn: float  # true plectonemic slope dZ/dn
    buckling_turns: float  # true crossing of top and line (relative to the centre)
    centre_turns: float  # hat centre in recorded turns (= encoder offset)
    turns: np.ndarray = field(repr=False)
    extension_nm: np.ndarray = field(repr=False)
    force_rows: np.ndarray = field(repr=False)
    sweep: np.ndarray = field(repr=False)  # "up" / "down"
    time_s: np.ndarray = field(repr=False)


def marko_siggia_z(f: float, A: float, kT: float) -> float:
    """Relative extension from ``f A / kT = z + 1/(4 (1 - z)^2) - 1/4`` (own root finder)."""
    F = f * A / kT
    return brentq(lambda z: z + 0.25 / (1 - z) ** 2 - 0.25 - F, 0.0, 1 - 1e-12, xtol=1e-15)


def plectonemic_Z(n, Z0: float, L: float, rho: float, theta: float, k3k0: float):
    """``Z`` solving the link balance eq. (14) at ``n`` turns (positive supercoiling)."""
    s2, t2 = math.sin(2 * theta), math.tan(2 * theta)
    # n = L/(4 pi rho) [ (K0/K3)(tan 2t - sin 2t) + sin 2t (1 - Z/Z0) ]
    return Z0 * (1.0 - (4 * math.pi * rho * np.asarray(n) / L - (t2 - s2) / k3k0) / s2)


def _softmin(a, b, width):
    if width <= 0:
        return np.minimum(a, b)
    m = np.minimum(a, b)
    return m - width * np.log1p(np.exp(-np.abs(a - b) / width))


def make_curve(
    force: float,
    theta: float,
    k3k0: float,
    *,
    basepairs: float = 48502,
    A: float = 51.0,
    kT: float = 4.173,
    rng=None,
    noise_nm: float = 15.0,
    drift_nm: float = 0.0,
    offset_nm: float = 0.0,
    encoder_offset: float = 0.0,
    step: float = 1.0,
    n_min: float | None = None,
    n_max: float | None = None,
    end_fraction: float = 0.25,
    c2: float | None = None,
    c4: float = 0.005,
    corner_nm: float = 15.0,
    hysteresis_turns: float = 2.0,
    symmetric_below_pN: float = 0.5,
    force_jitter: float = 0.0,
    surface_nm: float | None = None,
    sweeps: str = "updown",
    dwell_s: float = 1.0,
) -> LabCurve:
    """One force's hat curve as recorded (see the module docstring)."""
    rng = np.random.default_rng() if rng is None else rng
    L = basepairs * RISE_NM
    rho = math.sqrt(A * kT * PHI3_COEFF * theta**4 / force)
    z0 = marko_siggia_z(force, A, kT)
    Z0 = z0 * L
    nb = brentq(lambda n: plectonemic_Z(n, Z0, L, rho, theta, k3k0) - Z0, 0, 1e6)
    if c2 is None:
        c2 = 0.04 / (1 + 2 * force)

    def top(n):
        u = np.asarray(n) / nb
        return Z0 * (1 - c2 * u**2 - c4 * u**4)

    n_cross = brentq(lambda n: top(n) - plectonemic_Z(n, Z0, L, rho, theta, k3k0), 0, 2 * nb)
    n_end = brentq(lambda n: plectonemic_Z(n, Z0, L, rho, theta, k3k0) - end_fraction * Z0, 0, 1e6)
    lo = -min(n_end, 1.2 * nb) if n_min is None else n_min
    hi = n_end if n_max is None else n_max
    grid = np.arange(math.ceil(lo / step) * step, hi + 1e-9, step)
    if sweeps == "updown":
        n_true = np.concatenate([grid, grid[::-1]])
        sweep = np.array(["up"] * grid.size + ["down"] * grid.size)
    else:
        n_true, sweep = grid, np.array(["up"] * grid.size)
    t = np.arange(n_true.size) * dwell_s

    def branch(n, up: bool):
        a = np.abs(n) if force < symmetric_below_pN else n
        tp = top(np.minimum(a, n_cross))  # the top is not continued past the crossing
        pl = plectonemic_Z(a, Z0, L, rho, theta, k3k0)
        z = _softmin(tp, pl, corner_nm)
        if up:  # metastable top beyond the crossing, then a jump
            z = np.where((a > n_cross) & (a < n_cross + hysteresis_turns), tp, z)
        if force >= symmetric_below_pN:  # denaturing negative side: top, then nearly flat
            neg = n < 0
            flat = top(-nb) - 0.05 * abs(
                plectonemic_Z(1, Z0, L, rho, theta, k3k0)
                - plectonemic_Z(0, Z0, L, rho, theta, k3k0)
            ) * np.maximum(0, -n - nb)
            z = np.where(neg, np.where(-n < nb, top(n), flat), z)
        return z

    Z = np.where(sweep == "up", branch(n_true, True), branch(n_true, False))
    if surface_nm is not None:  # the bead meets the surface: an end plateau
        Z = -_softmin(-Z, -np.full(Z.shape, surface_nm), corner_nm)
    Z = Z + offset_nm + drift_nm * t / max(t[-1], 1.0)
    if noise_nm > 0:
        Z = Z + rng.normal(0, noise_nm, Z.size)
    f_rows = (
        force * (1 + force_jitter * rng.standard_normal(Z.size))
        if force_jitter
        else np.full(Z.size, force)
    )
    slope = plectonemic_Z(1, Z0, L, rho, theta, k3k0) - plectonemic_Z(0, Z0, L, rho, theta, k3k0)
    return LabCurve(
        force,
        theta,
        rho,
        k3k0,
        z0,
        float(slope),
        float(n_cross),
        float(encoder_offset),
        n_true + encoder_offset,
        Z,
        f_rows,
        sweep,
        t,
    )


def make_dataset(rows=LAMBDA_ROWS, *, seed: int | None = 0, **kw) -> list[LabCurve]:
    """One :class:`LabCurve` per ``(force, theta, K3/K0)`` row, seeded."""
    rng = np.random.default_rng(seed)
    return [make_curve(f, th, k, rng=rng, **kw) for f, th, k in rows]


def write_csv(
    curves,
    path,
    *,
    columns=("force_pN", "turns", "extension_nm"),
    delimiter: str = ",",
    extension_scale: float = 1.0,
    extra_sweep: bool = False,
    blank_every: int = 0,
) -> Path:
    """Write curves as one table; ``columns`` renames (force, turns, extension).

    ``extension_scale`` multiplies the extension (1e-3 writes micrometres);
    ``blank_every`` leaves the extension cell of every k-th row empty (as pandas/Excel
    write NaN).
    """
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh, delimiter=delimiter)
        hdr = list(columns) + (["sweep"] if extra_sweep else [])
        w.writerow(hdr)
        k = 0
        for c in curves:
            for f, n, z, s in zip(c.force_rows, c.turns, c.extension_nm, c.sweep, strict=True):
                k += 1
                cell = (
                    "" if blank_every and k % blank_every == 0 else repr(float(z) * extension_scale)
                )
                row = [repr(float(f)), repr(float(n)), cell] + ([s] if extra_sweep else [])
                w.writerow(row)
    return path


def write_per_force(curves, directory, *, with_force_column: bool = False) -> list[Path]:
    """One file per force, ``f_<force>pN.csv`` with columns turns, extension_nm."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for c in curves:
        p = d / f"f_{c.force_pN:g}pN.csv"
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow((["force_pN"] if with_force_column else []) + ["turns", "extension_nm"])
            for f, n, z in zip(c.force_rows, c.turns, c.extension_nm, strict=True):
                w.writerow(
                    ([repr(float(f))] if with_force_column else [])
                    + [repr(float(n)), repr(float(z))]
                )
        out.append(p)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--noise-nm", type=float, default=15.0)
    p.add_argument("--drift-nm", type=float, default=0.0)
    p.add_argument("--offset-nm", type=float, default=0.0)
    p.add_argument("--encoder-offset", type=float, default=0.0)
    p.add_argument("--step", type=float, default=1.0)
    args = p.parse_args(argv)
    curves = make_dataset(
        seed=args.seed,
        noise_nm=args.noise_nm,
        drift_nm=args.drift_nm,
        offset_nm=args.offset_nm,
        encoder_offset=args.encoder_offset,
        step=args.step,
    )
    write_csv(curves, args.out, extra_sweep=True)
    print(f"wrote {len(curves)} forces to {args.out}")
    for c in curves:
        print(
            f"  f = {c.force_pN:g} pN: theta {c.theta:.4f}, rho {c.rho_nm:.4f} nm, "
            f"K3/K0 {c.k3k0:.4f}, z0 {c.z0:.5f}, buckling {c.buckling_turns:.1f} turns"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
