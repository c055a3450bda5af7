"""Reading response-curve CSV files and writing the extraction table.

Input format: a header with exactly the columns ``force_pN, turns, extension_nm`` (any
order, surrounding spaces ignored), then one row per measured point; any number of
forces, rows in any order.  Blank lines and lines starting with ``#`` are skipped.
Every other problem is an error naming the file, the line number and the column:
unknown or missing columns, non-numeric or NaN cells, negative or zero force, negative
extension, an empty file, or fewer than ``min_forces`` distinct forces.  NaN rows can
be dropped instead with ``drop_nan_rows=True``; they are then *reported* (logged and
listed in :attr:`ResponseData.dropped_lines`), never silently dropped.
"""

from __future__ import annotations

import csv
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import DataError

__all__ = ["REQUIRED_COLUMNS", "ResponseData", "read_response_csv", "write_rows_csv"]

log = logging.getLogger(__name__)

#: Columns of the input CSV.
REQUIRED_COLUMNS = ("force_pN", "turns", "extension_nm")


@dataclass
class ResponseData:
    """Response curves grouped by force.

    Attributes
    ----------
    curves : dict
        ``{force_pN: (turns, extension_nm)}`` with the points of each force sorted by turns.
    lines : dict
        ``{force_pN: line numbers}`` of the points, in the same order.
    dropped_lines : list of int
        Line numbers of NaN rows dropped on request.
    source : str
        File name (for messages).
    """

    curves: dict[float, tuple[np.ndarray, np.ndarray]]
    lines: dict[float, np.ndarray] = field(default_factory=dict)
    dropped_lines: list[int] = field(default_factory=list)
    source: str = ""

    @property
    def forces(self) -> list[float]:
        return sorted(self.curves)


def _group_forces(force: np.ndarray, rel_tol: float = 1e-6) -> np.ndarray:
    """Label forces that agree to ``rel_tol`` as one force (returns the representative)."""
    order = np.argsort(force, kind="stable")
    rep = np.empty_like(force)
    current = None
    for i in order:
        f = force[i]
        if current is None or abs(f - current) > rel_tol * max(abs(current), 1e-12):
            current = f
        rep[i] = current
    return rep


def read_response_csv(path: str | Path, *, min_forces: int = 2, drop_nan_rows: bool = False,
                      min_points_per_force: int = 3) -> ResponseData:
    """Read a magnetic-tweezer CSV file (see module docstring).

    Parameters
    ----------
    path : str or Path
        The file.
    min_forces : int
        Fewest distinct forces accepted (the persistence fit and the force plots need
        several).
    drop_nan_rows : bool
        Drop (and report) rows containing NaN instead of failing.
    min_points_per_force : int
        Fewest points accepted for one force.

    Returns
    -------
    ResponseData

    Raises
    ------
    DataError
        On any problem, with file, line and column in the message.
    """
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise DataError(f"{name}: no such file")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{name}: cannot read file ({exc})") from None
    rows = list(csv.reader(text.splitlines()))
    header, header_line = None, 0
    data_rows: list[tuple[int, list[str]]] = []
    for lineno, row in enumerate(rows, start=1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        if header is None:
            header, header_line = [c.strip() for c in row], lineno
        else:
            data_rows.append((lineno, row))
    if header is None:
        raise DataError(f"{name}: empty file (expected a header {','.join(REQUIRED_COLUMNS)})")
    unknown = [c for c in header if c not in REQUIRED_COLUMNS]
    if unknown:
        raise DataError(f"{name}:{header_line}: unknown column {unknown[0]!r} "
                        f"(expected exactly {', '.join(REQUIRED_COLUMNS)})")
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise DataError(f"{name}:{header_line}: missing column {missing[0]!r}")
    dup = [c for c in REQUIRED_COLUMNS if header.count(c) > 1]
    if dup:
        raise DataError(f"{name}:{header_line}: column {dup[0]!r} appears twice")
    if not data_rows:
        raise DataError(f"{name}: no data rows after the header")
    col = {c: header.index(c) for c in REQUIRED_COLUMNS}
    vals = np.empty((len(data_rows), 3))
    linenos = np.empty(len(data_rows), dtype=int)
    keep = np.ones(len(data_rows), dtype=bool)
    dropped: list[int] = []
    for k, (lineno, row) in enumerate(data_rows):
        if len(row) != len(header):
            raise DataError(f"{name}:{lineno}: expected {len(header)} cells, got {len(row)}")
        linenos[k] = lineno
        has_nan = False
        for j, c in enumerate(REQUIRED_COLUMNS):
            cell = row[col[c]].strip()
            try:
                v = float(cell)
            except ValueError:
                shown = cell if cell else "<empty>"
                raise DataError(f"{name}:{lineno}: non-numeric value {shown!r} in column {c!r}"
                                ) from None
            if math.isnan(v):
                if not drop_nan_rows:
                    raise DataError(f"{name}:{lineno}: NaN in column {c!r} (fix the row or use "
                                    f"--drop-nan-rows to drop such rows)")
                has_nan = True
            elif math.isinf(v):
                raise DataError(f"{name}:{lineno}: infinite value in column {c!r}")
            vals[k, j] = v
        if has_nan:
            keep[k] = False
            dropped.append(lineno)
            continue
        f, _, ext = vals[k]
        if f <= 0:
            raise DataError(f"{name}:{lineno}: force_pN must be positive, got {f:g}")
        if ext < 0:
            raise DataError(f"{name}:{lineno}: negative extension_nm {ext:g}")
    if dropped:
        log.warning("%s: dropped %d NaN row(s) at line(s) %s", name, len(dropped),
                    ", ".join(map(str, dropped)))
    vals, linenos = vals[keep], linenos[keep]
    if vals.shape[0] == 0:
        raise DataError(f"{name}: no valid data rows")
    rep = _group_forces(vals[:, 0])
    forces = np.unique(rep)
    if forces.size < min_forces:
        shown = ", ".join(f"{f:g}" for f in forces)
        raise DataError(f"{name}: found {forces.size} force(s) ({shown} pN); need at least "
                        f"{min_forces} to extract and fit across forces")
    curves, lines = {}, {}
    for f in forces:
        idx = np.flatnonzero(rep == f)
        idx = idx[np.argsort(vals[idx, 1], kind="stable")]
        if idx.size < min_points_per_force:
            raise DataError(f"{name}: force {f:g} pN has only {idx.size} point(s)")
        curves[float(f)] = (vals[idx, 1].copy(), vals[idx, 2].copy())
        lines[float(f)] = linenos[idx]
    return ResponseData(curves=curves, lines=lines, dropped_lines=dropped, source=name)


def write_rows_csv(rows: list[dict], path: str | Path, columns=None) -> Path:
    """Write a list of dicts as CSV (floats in full precision)."""
    path = Path(path)
    columns = list(columns or (rows[0].keys() if rows else []))
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            out = []
            for c in columns:
                v = r[c]
                if isinstance(v, bool | np.bool_):
                    out.append(int(v))
                elif isinstance(v, float | np.floating):
                    out.append(repr(float(v)))
                else:
                    out.append(v)
            w.writerow(out)
    return path
