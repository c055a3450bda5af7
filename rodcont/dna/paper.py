"""Reference data of Neukirch's paper: Tables 1 and 2, and the kT that makes them consistent.

The paper does not state the kT it used.  Each row (f, theta, rho) of a table together
with the table's persistence length A fixes it through the ply relation (eq. (7)) with
``K0 = A kT``:

    kT_row = f rho^2 / (A phi3(theta)).

The values are printed to 3 digits, so each row only determines kT within its rounding
bound ``2 (d rho)/rho + 4 (d theta)/theta`` (half a unit of the last printed digit,
worst case, for the paper's ``phi3 ~ theta^4``).  The forces are taken as exact (they are
the experiment's set points, also listed in the figure captions) and A (an integer in
the paper) is common to all rows, so it shifts kT for the whole table but not the spread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ply import Phi3, load_phi3
from .units import BOLTZMANN_PN_NM_PER_K, RISE_NM_PER_BP

__all__ = [
    "PaperTable",
    "TABLE1",
    "TABLE2",
    "TableKT",
    "kT_from_ply_relation",
    "self_consistent_kT",
]


def _half_unit(text: str) -> float:
    """Half a unit of the last printed digit of a decimal number string."""
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 0.5 * 10.0 ** (-decimals)


@dataclass(frozen=True)
class PaperTable:
    """A results table of the paper, kept as the printed strings."""

    name: str
    basepairs: int
    A_nm: float
    buffer: str
    printed: tuple[tuple[str, str, str, str], ...]

    @property
    def length_nm(self) -> float:
        return self.basepairs * RISE_NM_PER_BP

    def column(self, j: int) -> np.ndarray:
        return np.array([float(r[j]) for r in self.printed])

    @property
    def force(self) -> np.ndarray:
        return self.column(0)

    @property
    def theta(self) -> np.ndarray:
        return self.column(1)

    @property
    def rho(self) -> np.ndarray:
        return self.column(2)

    @property
    def k3k0(self) -> np.ndarray:
        return self.column(3)

    def half_units(self, j: int) -> np.ndarray:
        """Rounding half-widths of column ``j``."""
        return np.array([_half_unit(r[j]) for r in self.printed])


TABLE1 = PaperTable(
    name="Table 1 (48 kbp, 10 mM phosphate)",
    basepairs=48000,
    A_nm=51.0,
    buffer="10 mM phosphate",
    printed=(
        ("0.25", "0.427", "6.85", "1.88"),
        ("0.33", "0.449", "6.60", "1.87"),
        ("0.44", "0.467", "6.17", "1.92"),
        ("0.57", "0.469", "5.47", "1.84"),
        ("0.74", "0.504", "5.55", "2.01"),
        ("1.1", "0.488", "4.26", "1.86"),
        ("1.31", "0.471", "3.64", "1.58"),
        ("2.2", "0.503", "3.21", "1.65"),
        ("2.95", "0.507", "2.81", "1.62"),
    ),
)

TABLE2 = PaperTable(
    name="Table 2 (11 kbp, 150 mM phosphate + 5 mM Mg2+)",
    basepairs=11000,
    A_nm=57.0,
    buffer="150 mM phosphate, 5 mM MgCl2",
    printed=(
        ("0.45", "0.307", "2.79", "1.09"),
        ("1.45", "0.319", "1.67", "1.00"),
        ("4.3", "0.348", "1.15", "0.99"),
    ),
)


def kT_from_ply_relation(force_pN, theta, rho_nm, A_nm: float, phi3: Phi3 | None = None):
    """kT (pN nm) implied by ``f = A kT phi3(theta) / rho^2`` for each (f, theta, rho)."""
    phi = load_phi3(phi3)
    return np.asarray(force_pN, float) * np.asarray(rho_nm, float) ** 2 / (A_nm * phi(theta))


@dataclass(frozen=True)
class TableKT:
    """kT implied by a table.

    Attributes
    ----------
    per_row : ndarray
        kT of each row.
    rel_bound : ndarray
        Worst-case relative rounding bound of each row's kT.
    adopted : float
        Adopted kT: the mean of the rows.
    spread : float
        Sample standard deviation of the rows.
    interval : (float, float)
        Intersection of all rows' rounding intervals (empty if lo > hi).
    A_interval : (float, float)
        Range of the adopted kT allowed by the rounding of A to its printed digits.
    temperature_K : float
        Temperature corresponding to the adopted kT.
    """

    per_row: np.ndarray
    rel_bound: np.ndarray
    adopted: float
    spread: float
    interval: tuple[float, float]
    A_interval: tuple[float, float]
    temperature_K: float


def self_consistent_kT(
    table: PaperTable, phi3: Phi3 | None = None, A_half_unit: float = 0.5
) -> TableKT:
    """The kT that makes ``table`` consistent with the ply relation (see module doc)."""
    kt = kT_from_ply_relation(table.force, table.theta, table.rho, table.A_nm, phi3)
    bound = 2 * table.half_units(2) / table.rho + 4 * table.half_units(1) / table.theta
    adopted = float(np.mean(kt))
    lo = float(np.max(kt * (1 - bound)))
    hi = float(np.min(kt * (1 + bound)))
    a_lo = adopted * table.A_nm / (table.A_nm + A_half_unit)
    a_hi = adopted * table.A_nm / (table.A_nm - A_half_unit)
    return TableKT(
        per_row=kt,
        rel_bound=bound,
        adopted=adopted,
        spread=float(np.std(kt, ddof=1)),
        interval=(lo, hi),
        A_interval=(a_lo, a_hi),
        temperature_K=adopted / BOLTZMANN_PN_NM_PER_K,
    )
