"""Raw magnetic-tweezer time traces in HDF5 (CALISTO layout) averaged into hat curves.

Layout read (``pip install "rodcont[hdf5]"`` for h5py)::

    /stage/t_s            time of every sample (s)
    /stage/mag_pos_mm     magnet position (mm)
    /stage/mag_rot_turn   magnet rotation (turns)
    /bead<ID>/z_nm        bead height of every sample (nm), same time base

The trace is cut into *steps*: runs of samples with constant magnet position and
rotation (within ``pos_tol_mm`` and ``rot_tol_turn``).  In each step the first
``settle_s`` seconds (the bead's response to the rotation or magnet move) are dropped
and the rest averaged into one point ``(turns, z)``; steps with nothing left are
skipped.  The force of a step is interpolated (log-linear) in a magnet-position → force
calibration table (CSV with columns ``mag_pos_mm, force_pN``); forces are then grouped
as in :func:`rodcont.dna.io.read_response_files`.  Each point is labelled ``up`` or
``down`` by the direction of the rotation step that led to it.
"""

from __future__ import annotations

import csv
import logging
from pathlib import Path

import numpy as np

from .errors import DataError
from .io import ResponseData, group_forces

__all__ = ["read_force_table", "average_steps", "read_calisto_h5"]

log = logging.getLogger(__name__)


def read_force_table(path) -> tuple[np.ndarray, np.ndarray]:
    """Magnet position (mm) and force (pN) columns of a calibration CSV, sorted."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such force table")
    with path.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh)]
    try:
        pos = np.array([float(r["mag_pos_mm"]) for r in rows])
        f = np.array([float(r["force_pN"]) for r in rows])
    except (KeyError, ValueError) as exc:
        raise DataError(
            f"{path}: force table needs numeric columns mag_pos_mm, force_pN ({exc})"
        ) from None
    if pos.size < 2 or np.any(f <= 0):
        raise DataError(f"{path}: force table needs >= 2 rows with positive forces")
    o = np.argsort(pos)
    return pos[o], f[o]


def average_steps(
    t, pos, rot, z, *, settle_s: float, pos_tol_mm: float = 1e-4, rot_tol_turn: float = 1e-3
):
    """Average each constant-(position, rotation) step after ``settle_s`` seconds.

    Returns
    -------
    pos, rot, z_mean, n_samples, direction : ndarray
        One entry per kept step; ``direction`` is +1 (rotation increased into the step),
        -1 or 0.
    """
    t, pos, rot, z = (np.asarray(v, dtype=float) for v in (t, pos, rot, z))
    if not (t.size == pos.size == rot.size == z.size) or t.size == 0:
        raise DataError(
            "time, magnet position, rotation and z traces must have one common, non-empty length"
        )
    new = np.ones(t.size, dtype=bool)
    new[1:] = (np.abs(np.diff(pos)) > pos_tol_mm) | (np.abs(np.diff(rot)) > rot_tol_turn)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], t.size)
    out = []
    last_rot = None
    for a, b in zip(starts, ends, strict=True):
        keep = np.arange(a, b)[(t[a:b] - t[a]) >= settle_s]
        zz = z[keep]
        zz = zz[np.isfinite(zz)]
        r = float(np.mean(rot[a:b]))
        if zz.size:
            d = 0 if last_rot is None else int(np.sign(r - last_rot))
            out.append((float(np.mean(pos[a:b])), r, float(np.mean(zz)), zz.size, d))
        last_rot = r
    if not out:
        raise DataError(f"no step lasts longer than the settling time {settle_s:g} s")
    arr = np.array(out, dtype=float)
    return arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3].astype(int), arr[:, 4].astype(int)


def read_calisto_h5(
    path,
    *,
    force_table,
    bead: str | None = None,
    settle_s: float = 0.5,
    force_rel_tol: float = 0.02,
    min_forces: int = 2,
) -> ResponseData:
    """Hat curves of one bead from a CALISTO HDF5 file (see the module docstring)."""
    try:
        import h5py
    except ImportError:
        raise DataError('HDF5 input needs h5py: pip install "rodcont[hdf5]"') from None
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    tab_pos, tab_f = read_force_table(force_table)
    with h5py.File(path, "r") as h:
        try:
            st = h["stage"]
            t, pos, rot = (np.asarray(st[k]) for k in ("t_s", "mag_pos_mm", "mag_rot_turn"))
        except KeyError as exc:
            raise DataError(
                f"{path}: not the CALISTO layout, missing /stage/{{t_s, mag_pos_mm, "
                f"mag_rot_turn}} ({exc})"
            ) from None
        beads = sorted(k for k in h if k.startswith("bead") and "z_nm" in h[k])
        if not beads:
            raise DataError(f"{path}: no /bead*/z_nm dataset")
        name = bead if bead is not None else beads[0]
        if name not in beads:
            raise DataError(f"{path}: no bead {name!r} (beads: {', '.join(beads)})")
        z = np.asarray(h[name]["z_nm"])
    p, r, zm, ns, d = average_steps(t, pos, rot, z, settle_s=settle_s)
    if np.any((p < tab_pos[0]) | (p > tab_pos[-1])):
        raise DataError(
            f"{path}: magnet positions {p.min():g}..{p.max():g} mm outside the "
            f"force table's {tab_pos[0]:g}..{tab_pos[-1]:g} mm"
        )
    f = np.exp(np.interp(p, tab_pos, np.log(tab_f)))
    rep = group_forces(f, force_rel_tol)
    uniq = np.unique(rep)
    if uniq.size < min_forces:
        raise DataError(f"{path}: found {uniq.size} force(s); need at least {min_forces}")
    curves, sweeps = {}, {}
    for fv in uniq:
        idx = np.flatnonzero(rep == fv)
        idx = idx[np.argsort(r[idx], kind="stable")]
        curves[float(fv)] = (r[idx].copy(), zm[idx].copy())
        sweeps[float(fv)] = np.where(d[idx] >= 0, "up", "down")
    log.info(
        "%s (%s): %d steps averaged into %d forces (settling %g s dropped per step)",
        path,
        name,
        p.size,
        uniq.size,
        settle_s,
    )
    return ResponseData(curves=curves, source=f"{path}:{name}", sweeps=sweeps)
