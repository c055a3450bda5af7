"""Up and down sweeps extracted separately, and their difference.

With a ``sweep`` column (or the HDF5 step directions) each force's points are split by
sweep label and the whole extraction is run on each part.  The difference of the two
results at each force, with the errors of the two parts added in quadrature (the parts
share no points; what they share — A given, the offset — cancels in the difference),
shows hysteresis or drift between the sweeps.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import DataError
from .extract import ExtractionResult, extract

__all__ = ["SWEEP_COLUMNS", "extract_by_sweep", "sweep_difference_rows"]

SWEEP_COLUMNS = (
    "force_pN",
    "quantity",
    "up",
    "up_err",
    "down",
    "down_err",
    "difference",
    "difference_err",
    "pull",
)


def extract_by_sweep(data, **kwargs) -> dict[str, ExtractionResult]:
    """Run :func:`rodcont.dna.extract.extract` on the ``up`` and ``down`` points apart."""
    sweeps = getattr(data, "sweeps", None)
    if not sweeps:
        raise DataError("no sweep labels in the data (a 'sweep' column with up/down)")
    out = {}
    for label in ("up", "down"):
        part = {}
        for f, (n, z) in data.curves.items():
            m = np.asarray(sweeps[f]) == label
            if np.count_nonzero(m) >= 3:
                part[f] = (n[m], z[m])
        if not part:
            raise DataError(f"no points labelled {label!r} in the sweep column")
        out[label] = extract(part, **kwargs)
    return out


def sweep_difference_rows(parts: dict[str, ExtractionResult]) -> list[dict]:
    """Per force and quantity (theta, rho, K3/K0): up, down, difference and its pull."""
    up = {r.force_pN: r for r in parts["up"].forces}
    down = {r.force_pN: r for r in parts["down"].forces}
    rows = []
    for f in sorted(set(up) & set(down)):
        for q in ("theta_rad", "rho_nm", "K3_over_K0"):
            a, ea = getattr(up[f], q), getattr(up[f], q + "_err")
            b, eb = getattr(down[f], q), getattr(down[f], q + "_err")
            e = math.hypot(ea, eb)
            rows.append(
                dict(
                    force_pN=f,
                    quantity=q,
                    up=a,
                    up_err=ea,
                    down=b,
                    down_err=eb,
                    difference=a - b,
                    difference_err=e,
                    pull=(a - b) / e if e > 0 else float("nan"),
                )
            )
    return rows
