"""Branches, labelled points, and results written while the run goes.

Output folder layout::

    summary.json            metadata, timing, branches, special points (rewritten as it grows)
    branch_<id>.csv         one row per point, in arclength order (flushed row by row, each
                            two steps after its point: a zero found late is inserted in order)
    solutions/<LABEL>.npz   full solution of every labelled point (restart from any label)
    branch_<id>.npz         all points of a branch (written when the branch ends)
"""

from __future__ import annotations

import csv
import json
import logging
import os
import platform
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .nullspace import Bases

log = logging.getLogger(__name__)


@dataclass
class Point:
    """One converged point of a branch."""

    step: int
    u: np.ndarray
    tangent: np.ndarray
    mesh: np.ndarray
    params: dict[str, float]
    monitors: dict[str, float]
    ds: float
    iterations: int
    error: float
    tests: dict[str, float]
    label: str = ""
    type: str = ""
    s: float = 0.0  # arclength from the branch start
    nullspace: Bases | None = None  # near-null bases (subspace BP test)
    fac: Any = None  # factorisation, kept only while the point is tested
    multiplicity: int = 1
    exact: bool = True  # tangent and tests from a factorisation at the point (not a chord's)

    @property
    def bp_sign(self) -> float:
        """Sign of det [F_u; (W t)ᵀ] (the branch-point test), from ``tests``."""
        return self.tests.get("bp_sign", 0.0)

    @property
    def logdet(self) -> float:
        """log |det [F_u; (W t)ᵀ]|, from ``tests``."""
        return self.tests.get("bp_logdet", 0.0)


@dataclass
class Stop:
    """Why a branch ended (a status, as scipy's ``solve_bvp`` reports one).

    ``kind``: ``"bound"`` (a parameter or monitor left its ``bounds``), ``"event"`` (an event
    with ``stop``), ``"max_steps"``, ``"min_step"`` (the step fell below ``ds_min``) or
    ``"interrupted"`` (an exception or Ctrl-C). ``label``: the located point where it ended
    (``""`` if none); ``name``/``value``: the bound's or event's parameter or monitor and its
    value there; ``event``: the :class:`~rodcont.continuation.Event` that fired.
    """

    kind: str
    message: str
    label: str = ""
    name: str | None = None
    value: float | None = None
    event: Any = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "label": self.label,
            "name": self.name,
            "value": self.value,
            "message": self.message,
        }


@dataclass
class Branch:
    id: int
    free: list[str]
    parameter: str
    parent: str | None = None
    points: list[Point] = field(default_factory=list)
    special: list[Point] = field(default_factory=list)
    stop: Stop | None = None

    @property
    def stop_reason(self) -> str:
        """The stop's message (``""`` while the branch runs)."""
        return self.stop.message if self.stop is not None else ""


class ResultWriter:
    """Writes CSV rows, labelled solutions and the summary as the run goes.

    ``listener``, if given, is called as ``listener(event, branch, point)`` with event
    ``"open"``, ``"point"`` (as each row is written), ``"special"`` or ``"close"`` (point
    None for open/close): progress displays (:class:`rodcont.progress.RunProgress`)."""

    def __init__(
        self,
        out: str | os.PathLike | None,
        metadata: dict[str, Any],
        listener: Callable[[str, Branch, Point | None], None] | None = None,
    ):
        self.out = Path(out) if out is not None else None
        self.meta = metadata
        self.listener = listener
        self.branches: list[dict[str, Any]] = []
        self.special: list[dict[str, Any]] = []
        self.transitions: list[dict[str, Any]] = []
        self.timing: dict[str, float] = {}
        self._csv: dict[int, tuple[Any, Any, list[str]]] = {}
        self._counters: dict[str, int] = {}
        if self.out is not None:
            (self.out / "solutions").mkdir(parents=True, exist_ok=True)

    # -- labels ----------------------------------------------------------------------------
    def new_label(self, kind: str) -> str:
        self._counters[kind] = self._counters.get(kind, 0) + 1
        return f"{kind}{self._counters[kind]}"

    # -- branches --------------------------------------------------------------------------
    def set_branch_info(self, br: Branch, **info: Any) -> None:
        """Add entries (e.g. the problem's structure) to a branch's record in summary.json."""
        next(b for b in self.branches if b["id"] == br.id).update(info)
        self.write_summary()

    def add_transition(self, record: dict[str, Any]) -> None:
        """Record a structure change (summary.json ``transitions``)."""
        self.transitions.append(record)
        self.write_summary()

    def next_branch_id(self) -> int:
        """Branch ids are the run's (every problem of a run numbers its branches here)."""
        return len(self.branches) + 1

    def open_branch(self, br: Branch, columns: list[str]) -> None:
        info: dict[str, Any] = {
            "id": br.id,
            "file": f"branch_{br.id}.csv",
            "parent": br.parent,
            "parameter": br.parameter,
            "free": br.free,
            "points": 0,
            "stop_reason": "",
        }
        self.branches.append(info)
        if self.listener:
            self.listener("open", br, None)
        if self.out is None:
            return
        fh = open(self.out / info["file"], "w", newline="")
        w = csv.writer(fh)
        w.writerow(columns)
        fh.flush()
        self._csv[br.id] = (fh, w, columns)
        self.write_summary()

    def add_point(self, br: Branch, pt: Point) -> None:
        info = next(b for b in self.branches if b["id"] == br.id)
        info["points"] += 1
        if self.listener:
            self.listener("point", br, pt)
        if self.out is None:
            return
        fh, w, cols = self._csv[br.id]
        row = {
            "step": pt.step,
            "label": pt.label,
            "type": pt.type,
            "ds": pt.ds,
            "newton_iterations": pt.iterations,
            "error_estimate": pt.error,
            "arclength": pt.s,
            **pt.params,
            **pt.monitors,
            **{f"test_{k}": v for k, v in pt.tests.items()},
        }
        w.writerow([_fmt(row.get(c, "")) for c in cols])
        fh.flush()

    def add_special(self, br: Branch, pt: Point, arrays: dict[str, Any] | None = None) -> None:
        """Record a labelled point; its solution file gets ``arrays`` too (the profile)."""
        rec = {
            "label": pt.label,
            "type": pt.type,
            "branch": br.id,
            "step": pt.step,
            "parameters": dict(pt.params),
            "monitors": dict(pt.monitors),
            "error_estimate": pt.error,
            "multiplicity": pt.multiplicity,
        }
        self.special.append(rec)
        if self.listener:
            self.listener("special", br, pt)
        if self.out is not None:
            np.savez(
                self.out / "solutions" / f"{pt.label}.npz",
                **_point_arrays(pt),
                branch=br.id,
                free=np.array(br.free),
                parameter=br.parameter,
                **(arrays or {}),
            )
        self.write_summary()

    def close_branch(self, br: Branch) -> None:
        info = next(b for b in self.branches if b["id"] == br.id)
        info["stop_reason"] = br.stop_reason
        info["stop"] = br.stop.as_dict() if br.stop is not None else None
        if self.listener:
            self.listener("close", br, None)
        if self.out is None:
            return
        fh, _, _ = self._csv.pop(br.id)
        fh.close()
        if br.points:
            np.savez(
                self.out / f"branch_{br.id}.npz",
                u=np.array([p.u for p in br.points]),
                tangent=np.array([p.tangent for p in br.points]),
                mesh=np.array([p.mesh for p in br.points]),
                step=np.array([p.step for p in br.points]),
                label=np.array([p.label for p in br.points]),
            )
        self.write_summary()

    def write_summary(self) -> None:
        if self.out is None:
            return
        doc = {
            **self.meta,
            "timing": self.timing,
            "branches": self.branches,
            "special_points": self.special,
            "transitions": self.transitions,
        }
        tmp = self.out / "summary.json.tmp"
        tmp.write_text(json.dumps(doc, indent=2, default=_json_default))
        tmp.replace(self.out / "summary.json")


def _point_arrays(pt: Point) -> dict[str, Any]:
    return {
        "u": pt.u,
        "tangent": pt.tangent,
        "mesh": pt.mesh,
        "param_names": np.array(list(pt.params)),
        "param_values": np.array(list(pt.params.values())),
        "step": pt.step,
        "label": pt.label,
        "type": pt.type,
    }


def load_point(path: str | os.PathLike) -> dict[str, Any]:
    """Read a labelled solution written by :class:`ResultWriter` (for restarts)."""
    with np.load(path, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    d["params"] = dict(
        zip(d.pop("param_names").tolist(), d.pop("param_values").tolist(), strict=True)
    )
    return d


def _fmt(v: Any) -> Any:
    if isinstance(v, float | np.floating):
        return repr(float(v))  # full double precision, round-trips exactly
    return v


def _json_default(o: Any) -> Any:
    if isinstance(o, np.floating | np.integer):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def versions() -> dict[str, str]:
    import casadi
    import scipy

    from . import __version__

    casadi_version = casadi.__version__  # type: ignore[attr-defined]  # missing from CasADi's stubs
    return {
        "rodcont": __version__,
        "casadi": casadi_version,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "python": platform.python_version(),
    }
