"""Reading response-curve tables as labs write them, and writing the extraction table.

Input: one or several delimited text files (or a directory of them), a header line,
then one row per measured point; any number of forces, rows in any order.

* **Columns** are found by name: the force (``force_pN``, ``force``, ``Force (pN)``,
  ``f_pN``...), the turns (``turns``, ``rotations``, ``n``, ``magnet_turns``...), the
  extension (``extension_nm``, ``extension_um``, ``z_nm``, ``Extension (µm)``...), and
  optionally the sweep direction (``sweep``).  Names are compared case-insensitively,
  ignoring spaces, ``_`` and the unit.  A :class:`ColumnMap` names them explicitly
  (``--columns``).  Other columns are ignored (and logged).
* **Units** of the extension come from the name (``_um``, ``(µm)``, ``(nm)``...) or the
  map (nm, um, µm, mm); they are converted to nm.  Forces are in pN.
* **Delimiter**: comma, semicolon, tab or whitespace, detected from the header.
* **Empty cells** (as pandas and Excel write NaN) count as NaN; NaN rows are an error
  unless ``drop_nan_rows`` (then reported, never silently dropped).
* **Force per file**: a file without a force column takes its force from ``force``
  (one per file) or from its name (``..._0.5pN.csv``).
* **Force grouping**: row forces within ``force_rel_tol`` of each other (calibration
  jitter) form one force, represented by their mean.

Every problem is an error naming the file, the line number and the column: missing
columns, non-numeric cells, negative or zero force, negative extension, an empty file,
or fewer than ``min_forces`` distinct forces.
"""

from __future__ import annotations

import csv
import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import DataError

__all__ = [
    "REQUIRED_COLUMNS",
    "ColumnMap",
    "ResponseData",
    "read_response_csv",
    "read_response_files",
    "write_rows_csv",
    "group_forces",
]

log = logging.getLogger(__name__)

#: Canonical columns of the input (the extension in nm).
REQUIRED_COLUMNS = ("force_pN", "turns", "extension_nm")

_ALIASES = {
    "force": ("force", "forcepn", "f", "fpn", "pullingforce"),
    "turns": (
        "turns",
        "turn",
        "n",
        "rotations",
        "rotation",
        "magnetturns",
        "magrotturn",
        "rotturn",
        "nturns",
        "lk",
        "deltalk",
    ),
    "extension": (
        "extension",
        "extensionnm",
        "extensionum",
        "z",
        "znm",
        "zum",
        "height",
        "beadheight",
        "length",
    ),
    "sweep": ("sweep", "direction", "sweepdirection"),
}
_UNITS_NM = {"nm": 1.0, "um": 1e3, "µm": 1e3, "μm": 1e3, "micron": 1e3, "mm": 1e6}


def _norm(name: str) -> str:
    return re.sub(r"[\s_\-()\[\]/]", "", name.strip().lower())


def _unit_of(name: str) -> str | None:
    low = name.strip().lower()
    m = re.search(r"[(\[]\s*(nm|um|µm|μm|mm|pn)\s*[)\]]\s*$", low) or re.search(
        r"_(nm|um|µm|μm|mm|pn)$", low
    )
    return m.group(1) if m else None


def _strip_unit(name: str) -> str:
    low = name.strip().lower()
    low = re.sub(r"[(\[]\s*(nm|um|µm|μm|mm|pn)\s*[)\]]\s*$", "", low)
    low = re.sub(r"_(nm|um|µm|μm|mm)$", "", low)
    return _norm(low)


@dataclass(frozen=True)
class ColumnMap:
    """Explicit column names and extension unit (None: recognise by name).

    ``ColumnMap.parse("force=Force (pN),turns=rotations,extension=z_um,unit=um")``
    reads the command-line form.
    """

    force: str | None = None
    turns: str | None = None
    extension: str | None = None
    sweep: str | None = None
    extension_unit: str | None = None

    @classmethod
    def parse(cls, text: str) -> ColumnMap:
        kw = {}
        for part in filter(None, (p.strip() for p in text.split(","))):
            key, sep, val = part.partition("=")
            key = key.strip().lower()
            if not sep or key not in ("force", "turns", "extension", "sweep", "unit"):
                raise DataError(
                    f"--columns item {part!r}: expected force=NAME, turns=NAME, "
                    f"extension=NAME, sweep=NAME or unit=nm|um"
                )
            kw["extension_unit" if key == "unit" else key] = val.strip()
        return cls(**kw)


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
        File name(s) (for messages).
    sweeps : dict
        ``{force_pN: sweep labels}`` when the files have a sweep column.
    """

    curves: dict[float, tuple[np.ndarray, np.ndarray]]
    lines: dict[float, np.ndarray] = field(default_factory=dict)
    dropped_lines: list[int] = field(default_factory=list)
    source: str = ""
    sweeps: dict[float, np.ndarray] = field(default_factory=dict)

    @property
    def forces(self) -> list[float]:
        return sorted(self.curves)


def group_forces(force: np.ndarray, rel_tol: float = 1e-6) -> np.ndarray:
    """Representative force of every row: sorted forces whose consecutive gaps are
    within ``rel_tol`` form one group, represented by its mean."""
    force = np.asarray(force, dtype=float)
    order = np.argsort(force, kind="stable")
    rep = np.empty_like(force)
    start = 0
    for k in range(1, order.size + 1):
        if k == order.size or (
            force[order[k]] - force[order[k - 1]] > rel_tol * max(abs(force[order[k - 1]]), 1e-12)
        ):
            grp = order[start:k]
            g = force[grp]
            rep[grp] = g[0] if np.all(g == g[0]) else float(np.mean(g))
            start = k
    return rep


def _detect_delimiter(header: str) -> str | None:
    counts = {d: header.count(d) for d in (",", ";", "\t")}
    best = max(counts, key=counts.get)
    return best if counts[best] > 0 else None  # None: whitespace


def _split(line: str, delim: str | None) -> list[str]:
    if delim is None:
        return line.split()
    return next(csv.reader([line], delimiter=delim))


def _find(header: list[str], role: str, explicit: str | None, name: str, lineno: int):
    if explicit is not None:
        hits = [j for j, h in enumerate(header) if h.strip() == explicit.strip()]
        if not hits:
            raise DataError(
                f"{name}:{lineno}: no column {explicit!r} (given for the "
                f"{role}); columns are {', '.join(map(repr, header))}"
            )
        return hits[0]
    hits = [
        j
        for j, h in enumerate(header)
        if _strip_unit(h) in _ALIASES[role] or _norm(h) in _ALIASES[role]
    ]
    if len(hits) > 1:
        raise DataError(
            f"{name}:{lineno}: columns {', '.join(repr(header[j]) for j in hits)} "
            f"could all be the {role}; name one with --columns {role}=NAME"
        )
    return hits[0] if hits else None


def _force_from_name(path: Path) -> float | None:
    m = re.search(r"(\d+(?:\.\d+)?|\.\d+)\s*pn", path.stem.lower())
    return float(m.group(1)) if m else None


def _read_one(path: Path, cmap: ColumnMap, file_force: float | None, drop_nan_rows: bool):
    name = str(path)
    if not path.is_file():
        raise DataError(f"{name}: no such file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{name}: cannot read file ({exc})") from None
    lines = text.splitlines()
    header, header_line, delim = None, 0, None
    data_rows: list[tuple[int, list[str]]] = []
    for lineno, line in enumerate(lines, start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if header is None:
            delim = _detect_delimiter(line)
            header, header_line = [c.strip() for c in _split(line, delim)], lineno
        else:
            data_rows.append((lineno, _split(line, delim)))
    if header is None:
        raise DataError(
            f"{name}: empty file (expected a header with force, turns and "
            f"extension columns, e.g. {','.join(REQUIRED_COLUMNS)})"
        )
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise DataError(f"{name}:{header_line}: column {dup[0]!r} appears twice")
    jf = _find(header, "force", cmap.force, name, header_line)
    jn = _find(header, "turns", cmap.turns, name, header_line)
    je = _find(header, "extension", cmap.extension, name, header_line)
    js = _find(header, "sweep", cmap.sweep, name, header_line)
    for role, j in (("turns", jn), ("extension", je)):
        if j is None:
            canon = "turns" if role == "turns" else "extension_nm"
            raise DataError(
                f"{name}:{header_line}: missing column {canon!r} (no column "
                f"recognised as the {role}; name it with --columns {role}=NAME)"
            )
    if jf is None:
        if file_force is None:
            file_force = _force_from_name(path)
        if file_force is None:
            raise DataError(
                f"{name}:{header_line}: missing column 'force_pN' (give the force "
                f"of this file with --force, a force column, or a name like "
                f"..._0.5pN.csv)"
            )
    elif file_force is not None:
        raise DataError(f"{name}: has a force column {header[jf]!r} and --force was given; use one")
    unit = cmap.extension_unit or _unit_of(header[je]) or "nm"
    if unit not in _UNITS_NM:
        raise DataError(f"{name}: unknown extension unit {unit!r} (nm, um, mm)")
    scale = _UNITS_NM[unit]
    used = {j for j in (jf, jn, je, js) if j is not None}
    extra = [h for j, h in enumerate(header) if j not in used]
    if extra:
        log.info("%s: ignoring column(s) %s", name, ", ".join(map(repr, extra)))
    if unit != "nm":
        log.info("%s: extension column %r in %s, converted to nm", name, header[je], unit)
    if not data_rows:
        raise DataError(f"{name}: no data rows after the header")
    roles = [("force_pN", jf), ("turns", jn), ("extension_nm", je)]
    vals = np.empty((len(data_rows), 3))
    linenos = np.empty(len(data_rows), dtype=int)
    sweeps = np.empty(len(data_rows), dtype=object)
    keep = np.ones(len(data_rows), dtype=bool)
    dropped: list[int] = []
    for k, (lineno, row) in enumerate(data_rows):
        if len(row) != len(header):
            raise DataError(f"{name}:{lineno}: expected {len(header)} cells, got {len(row)}")
        linenos[k] = lineno
        has_nan = False
        for j, (c, col) in enumerate(roles):
            if col is None:
                vals[k, j] = file_force
                continue
            cell = row[col].strip()
            try:
                v = float(cell) if cell else math.nan
            except ValueError:
                raise DataError(
                    f"{name}:{lineno}: non-numeric value {cell!r} in column {header[col]!r}"
                ) from None
            if math.isnan(v):
                if not drop_nan_rows:
                    what = "empty cell" if not cell else "NaN"
                    raise DataError(
                        f"{name}:{lineno}: {what} in column {header[col]!r} (fix "
                        f"the row or use --drop-nan-rows to drop such rows)"
                    )
                has_nan = True
            elif math.isinf(v):
                raise DataError(f"{name}:{lineno}: infinite value in column {header[col]!r}")
            vals[k, j] = v * (scale if c == "extension_nm" else 1.0)
        sweeps[k] = row[js].strip().lower() if js is not None else ""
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
        log.warning(
            "%s: dropped %d NaN row(s) at line(s) %s",
            name,
            len(dropped),
            ", ".join(map(str, dropped)),
        )
    return vals[keep], linenos[keep], sweeps[keep], dropped, js is not None


def _expand(paths) -> list[Path]:
    out: list[Path] = []
    for p in [paths] if isinstance(paths, str | Path) else list(paths):
        p = Path(p)
        if p.is_dir():
            files = sorted(
                q for q in p.iterdir() if q.suffix.lower() in (".csv", ".tsv", ".txt", ".dat")
            )
            if not files:
                raise DataError(f"{p}: directory holds no .csv, .tsv, .txt or .dat file")
            out += files
        else:
            out.append(p)
    return out


def read_response_files(
    paths,
    *,
    columns: ColumnMap | None = None,
    forces=None,
    min_forces: int = 2,
    drop_nan_rows: bool = False,
    min_points_per_force: int = 3,
    force_rel_tol: float = 0.02,
) -> ResponseData:
    """Read one or several files or directories (see the module docstring).

    Parameters
    ----------
    paths : path or list of paths
        Files, or directories whose ``.csv/.tsv/.txt/.dat`` files are all read.
    columns : ColumnMap, optional
        Explicit column names and extension unit.
    forces : list of float, optional
        Force of each file (files without a force column), in the order of ``paths``
        after expanding directories.
    min_forces : int
        Fewest distinct forces accepted.
    drop_nan_rows : bool
        Drop (and report) rows containing NaN or empty cells instead of failing.
    min_points_per_force : int
        Fewest points accepted for one force.
    force_rel_tol : float
        Relative tolerance of the force grouping.

    Returns
    -------
    ResponseData

    Raises
    ------
    DataError
        On any problem, with file, line and column in the message.
    """
    files = _expand(paths)
    cmap = columns or ColumnMap()
    if forces is not None and len(forces) != len(files):
        raise DataError(f"{len(forces)} --force value(s) for {len(files)} file(s)")
    if not force_rel_tol >= 0:
        raise DataError(f"force tolerance must be >= 0, got {force_rel_tol!r}")
    parts = [
        _read_one(p, cmap, None if forces is None else float(forces[k]), drop_nan_rows)
        for k, p in enumerate(files)
    ]
    name = ", ".join(map(str, files))
    vals = np.concatenate([q[0] for q in parts])
    linenos = np.concatenate([q[1] for q in parts])
    sweeps = np.concatenate([q[2] for q in parts])
    dropped = [ln for q in parts for ln in q[3]]
    has_sweep = any(q[4] for q in parts)
    if vals.shape[0] == 0:
        raise DataError(f"{name}: no valid data rows")
    rep = group_forces(vals[:, 0], force_rel_tol)
    uniq = np.unique(rep)
    if uniq.size < min_forces:
        shown = ", ".join(f"{f:g}" for f in uniq)
        raise DataError(
            f"{name}: found {uniq.size} force(s) ({shown} pN); need at least "
            f"{min_forces} to extract and fit across forces"
        )
    curves, lines, sw = {}, {}, {}
    for f in uniq:
        idx = np.flatnonzero(rep == f)
        idx = idx[np.argsort(vals[idx, 1], kind="stable")]
        if idx.size < min_points_per_force:
            raise DataError(
                f"{name}: force {f:g} pN has only {idx.size} point(s) (forces "
                f"that differ by calibration jitter are grouped within a relative "
                f"{force_rel_tol:g}: raise --force-tolerance)"
            )
        curves[float(f)] = (vals[idx, 1].copy(), vals[idx, 2].copy())
        lines[float(f)] = linenos[idx]
        if has_sweep:
            sw[float(f)] = sweeps[idx].astype(str)
    return ResponseData(curves=curves, lines=lines, dropped_lines=dropped, source=name, sweeps=sw)


def read_response_csv(
    path: str | Path,
    *,
    min_forces: int = 2,
    drop_nan_rows: bool = False,
    min_points_per_force: int = 3,
    columns: ColumnMap | None = None,
    force_rel_tol: float = 1e-6,
) -> ResponseData:
    """Read one file (see :func:`read_response_files`; forces grouped to 1e-6 here)."""
    return read_response_files(
        [path],
        columns=columns,
        min_forces=min_forces,
        drop_nan_rows=drop_nan_rows,
        min_points_per_force=min_points_per_force,
        force_rel_tol=force_rel_tol,
    )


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
