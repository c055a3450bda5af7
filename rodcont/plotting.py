"""Bifurcation diagrams from a run folder (summary.json + branch CSVs)."""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

log = logging.getLogger(__name__)

MARKERS = {
    "BP": ("s", "tab:red"),
    "LP": ("o", "tab:blue"),
    "UZ": ("^", "tab:green"),
    "EP": ("x", "black"),
    "MX": ("X", "tab:orange"),
}


def read_branch(path: Path) -> dict[str, list]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols: dict[str, list] = {k: [] for k in (rows[0].keys() if rows else [])}
    for r in rows:
        for k, v in r.items():
            try:
                cols[k].append(float(v))
            except ValueError:
                cols[k].append(v)
    return cols


def draw_special_points(ax, summary: dict, x: str, y: str) -> None:
    """Mark and label the special points of a run's summary that have both ``x`` and ``y``."""
    for sp in summary["special_points"]:
        vals = {**sp["parameters"], **sp["monitors"]}
        if x not in vals or y not in vals:
            continue
        mk, col = MARKERS.get(sp["type"], ("d", "gray"))
        ax.plot(vals[x], vals[y], mk, color=col, ms=7, mfc="none" if mk != "x" else col)
        ax.annotate(
            sp["label"], (vals[x], vals[y]), textcoords="offset points", xytext=(5, 5), fontsize=8
        )


def plot_run(
    run_dir: str | Path, x: str | None = None, y: str | None = None, out: str | Path | None = None
) -> Path:
    """Draw ``y`` against ``x`` for every branch, special points labelled; returns the PNG path.

    Defaults: x = the continuation parameter, y = the first monitor.
    """
    run_dir = Path(run_dir)
    summary_file = run_dir / "summary.json"
    if not summary_file.is_file():
        raise FileNotFoundError(f"no summary.json in {run_dir}: not a rodcont run folder")
    summary = json.loads(summary_file.read_text())
    x = x or summary["continuation_parameter"]
    y = y or (summary["monitors"][0] if summary["monitors"] else summary["parameters"][0])
    fig, ax = plt.subplots(figsize=(7, 5))
    for br in summary["branches"]:
        data = read_branch(run_dir / br["file"])
        for name in (x, y):
            if name not in data:
                raise KeyError(f"{name!r} is not a column of {br['file']} (columns: {list(data)})")
        ax.plot(
            data[x],
            data[y],
            "-",
            lw=1.4,
            label=f"branch {br['id']}" + (f" (from {br['parent']})" if br["parent"] else ""),
        )
    draw_special_points(ax, summary, x, y)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{summary['problem']}: {y} vs {x}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    out = Path(out) if out else run_dir / f"bifurcation_{y}_vs_{x}.png"
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    log.info("wrote %s", out)
    return out


def plot_all(run_dir: str | Path, x: str | None = None, y: str | None = None) -> list[Path]:
    """The bifurcation diagram, plus the pictures of the run's scene kind (the rod's:
    response curves, 3D rods at labelled points; :mod:`rodcont.registry`)."""
    from . import registry

    out = [plot_run(run_dir, x, y)]
    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    kind = registry.kinds().get(summary.get("scene_kind") or "")
    if kind is not None and kind.plotter is not None:
        out += kind.plotter(Path(run_dir))
    return out
