"""The ply relation ``f = K0 phi3(theta) / rho^2`` (paper eq. (7)), with pluggable phi3.

The paper fits its numerical ply solutions with ``phi3(theta) = 1.65805 theta^4``.  The
rod model's own ply solutions can replace that fit later: any callable, or a table of
(theta, phi) pairs read from a CSV file and interpolated (cubic spline or PCHIP).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from ..rod.ply import PAPER_FIT_COEFFICIENT
from .errors import DataError, DNAError

__all__ = [
    "PAPER_PHI3_COEFFICIENT",
    "Phi3",
    "PowerLawPhi3",
    "CallablePhi3",
    "TablePhi3",
    "load_phi3",
    "rho_from_theta",
]

#: Coefficient of the paper's fit phi3(theta) = 1.65805 theta^4.
PAPER_PHI3_COEFFICIENT: float = PAPER_FIT_COEFFICIENT

QUARTER_PI = math.pi / 4.0


class Phi3:
    """Base class: a function ``phi3(theta)`` defined on ``domain`` (rad)."""

    name: str = "phi3"
    domain: tuple[float, float] = (0.0, QUARTER_PI)

    def __call__(self, theta):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


class PowerLawPhi3(Phi3):
    """``phi3(theta) = coefficient * theta**power`` (the paper's fit by default)."""

    def __init__(self, coefficient: float = PAPER_PHI3_COEFFICIENT, power: float = 4.0):
        self.coefficient = float(coefficient)
        self.power = float(power)
        self.name = f"{self.coefficient:g} theta^{self.power:g}"
        self.domain = (0.0, QUARTER_PI)

    def __call__(self, theta):
        return self.coefficient * np.asarray(theta, dtype=float) ** self.power


class CallablePhi3(Phi3):
    """Wrap any vectorisable callable ``theta -> phi3(theta)``."""

    def __init__(
        self, func: Callable, domain: tuple[float, float] = (0.0, QUARTER_PI), name: str = ""
    ):
        if not callable(func):
            raise DNAError(f"phi3 must be callable, got {func!r}")
        self.func = func
        self.domain = (float(domain[0]), float(domain[1]))
        self.name = name or getattr(func, "__name__", "callable")

    def __call__(self, theta):
        return np.asarray(self.func(np.asarray(theta, dtype=float)), dtype=float)


class TablePhi3(Phi3):
    """Interpolation of a table of (theta, phi) values.

    ``method="spline"`` (default): not-a-knot cubic spline, fourth-order accurate for
    the smooth tables that ply computations produce; ``method="pchip"``: monotone
    piecewise cubic, for coarse or noisy tables (lower order).
    Outside ``[theta.min(), theta.max()]`` the function is undefined (NaN); the theta
    solver then reports that the root is not bracketed by the table.
    """

    def __init__(self, theta, phi, name: str = "table", method: str = "spline"):
        t = np.asarray(theta, dtype=float)
        p = np.asarray(phi, dtype=float)
        if t.ndim != 1 or t.shape != p.shape or t.size < 2:
            raise DataError("phi3 table needs at least two (theta, phi) rows")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise DataError("phi3 table contains non-finite values")
        order = np.argsort(t)
        t, p = t[order], p[order]
        if np.any(np.diff(t) <= 0):
            raise DataError("phi3 table has repeated theta values")
        if np.any(p < 0):
            raise DataError("phi3 table has negative phi values")
        self.theta, self.phi = t, p
        if method == "spline" and t.size >= 4:
            self._interp = CubicSpline(t, p, bc_type="not-a-knot", extrapolate=False)
        elif method in ("spline", "pchip"):
            self._interp = PchipInterpolator(t, p, extrapolate=False)
        else:
            raise DNAError(f"unknown interpolation method {method!r} (spline or pchip)")
        self.method = method
        self.domain = (float(t[0]), float(t[-1]))
        self.name = name

    def __call__(self, theta):
        return self._interp(np.asarray(theta, dtype=float))

    @classmethod
    def from_csv(cls, path: str | Path, method: str = "spline") -> TablePhi3:
        """Read a two-column CSV ``theta,phi`` (header optional, '#' comments allowed)."""
        path = Path(path)
        if not path.is_file():
            raise DataError(f"phi3 table file not found: {path}")
        thetas, phis = [], []
        with path.open(newline="") as fh:
            for lineno, row in enumerate(csv.reader(fh), start=1):
                if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                    continue
                if len(row) != 2:
                    raise DataError(f"{path}:{lineno}: expected 2 columns theta,phi, got {row}")
                try:
                    a, b = float(row[0]), float(row[1])
                except ValueError:
                    if not thetas and row[0].strip().lower().startswith("theta"):
                        continue  # header
                    raise DataError(f"{path}:{lineno}: non-numeric cell in {row}") from None
                if not (math.isfinite(a) and math.isfinite(b)):
                    raise DataError(f"{path}:{lineno}: non-finite value in {row}")
                thetas.append(a)
                phis.append(b)
        if len(thetas) < 2:
            raise DataError(f"{path}: phi3 table needs at least two rows")
        return cls(thetas, phis, name=path.name, method=method)


def load_phi3(spec=None) -> Phi3:
    """Turn ``spec`` into a :class:`Phi3`.

    ``None`` or ``"paper"`` gives the paper's ``1.65805 theta^4``; ``"uniform-ply"`` the
    closed form of the uniform ply from the conservation of the Kirchhoff Hamiltonian,
    ``sin^4 theta (1/2 + 1/cos 2 theta)`` (:func:`rodcont.rod.ply.ply_force`); a :class:`Phi3`
    is returned as is; a callable is wrapped; anything else is read as a CSV table path.
    """
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "paper"):
        return PowerLawPhi3()
    if isinstance(spec, str) and spec.strip().lower() == "uniform-ply":
        from ..rod.ply import ply_force

        eps = 1e-9  # the closed form is defined on the open interval (0, pi/4)
        return CallablePhi3(
            ply_force, domain=(eps, QUARTER_PI - eps), name="uniform ply sin^4(1/2 + 1/cos 2theta)"
        )
    if isinstance(spec, Phi3):
        return spec
    if callable(spec):
        return CallablePhi3(spec)
    return TablePhi3.from_csv(spec)


def rho_from_theta(theta, force_pN, K0, phi3: Phi3 | None = None):
    """Supercoiling radius from eq. (7): ``rho = sqrt(K0 phi3(theta) / f)`` (nm)."""
    phi3 = load_phi3(phi3)
    return np.sqrt(K0 * phi3(theta) / np.asarray(force_pN, dtype=float))
