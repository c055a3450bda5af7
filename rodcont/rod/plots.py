"""Pictures of a twisted-rod run folder: response curves and 3D rods at labelled points.

:func:`plot_rod_run` draws

* ``rod_extension_vs_turns.png``: the magnetic-tweezer response curve ``z = Z/L`` against the
  turns, every branch, special points labelled;
* ``rod_torque_vs_turns.png``: the axial moment against the turns;
* ``rod_<LABEL>.png``: the rod at every labelled point (the problem is rebuilt from the config
  stored in ``summary.json``), centreline coloured by arc length with a stripe along the
  material vector ``d1`` so that the twist is visible: 3D, side and top views, all with equal
  scales (:func:`rod_figure`).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..plotting import draw_special_points, read_branch  # noqa: E402
from .model import directors_np  # noqa: E402

log = logging.getLogger(__name__)


def _curve(run_dir: Path, summary: dict, y: str, ylabel: str, out: Path) -> Path | None:
    fig, ax = plt.subplots(figsize=(7, 5))
    drawn = False
    for br in summary["branches"]:
        data = read_branch(run_dir / br["file"])
        if "turns" not in data or y not in data:
            continue
        ax.plot(
            data["turns"],
            data[y],
            "-",
            lw=1.4,
            label=f"branch {br['id']}" + (f" (from {br['parent']})" if br["parent"] else ""),
        )
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    draw_special_points(ax, summary, "turns", y)
    ax.set_xlabel("turns n")
    ax.set_ylabel(ylabel)
    tension = summary.get("config", {}).get("load", {}).get("tension")
    ax.set_title(f"{summary['problem']}" + (f", f = {tension}" if tension is not None else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def rod_views(run_dir: str | Path) -> dict[str, object]:
    """:class:`~rodcont.rod.monitors.RodView` of every labelled solution of a run folder."""
    from ..collocation import Collocation
    from ..results import load_point
    from ..runner import build_problem
    from ..solution import Solution
    from .monitors import view

    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    cfg = {**summary["config"], "_source": summary.get("source")}  # user files: config's folder
    prob = build_problem(cfg)
    if not hasattr(prob, "layout"):
        raise ValueError(f"{summary['problem']!r} is not a 3D rod scene")
    d = cfg["discretization"]
    colls: dict[tuple, Collocation] = {}
    out = {}
    for f in sorted((run_dir / "solutions").glob("*.npz")):
        pt = load_point(f)
        with np.load(f) as z:
            free = [str(x) for x in z["free"]]
        key = tuple(free)
        if key not in colls:
            colls[key] = Collocation(prob, d["ntst"], d["ncol"], free)
        coll = colls[key]
        p_fixed = np.array([pt["params"][n] for n in coll.param_names])
        out[f.stem] = view(Solution(coll, pt["u"], p_fixed, pt["mesh"]), prob.layout)
    return out


def _cube(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and edge of the smallest axis-aligned cube around ``points`` (equal scales)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    return (lo + hi) / 2, max(float(np.max(hi - lo)), 1e-3) * 1.04


def side_direction(R: np.ndarray) -> np.ndarray:
    """Horizontal unit vector of the rod's largest horizontal extent (principal axis of its
    ``xy`` projection; ``e_x`` for a straight rod): the side view looks across it, so that a
    loop in a vertical plane is seen face on, not as a line."""
    xy = R[:, :2] - R[:, :2].mean(axis=0)
    if not np.any(np.abs(xy) > 1e-12):
        return np.array([1.0, 0.0])
    e = np.linalg.svd(xy, full_matrices=False)[2][0]
    return e if e[np.argmax(np.abs(e))] > 0 else -e


def rod_figure(v, label: str):
    """The rod of a :class:`~rodcont.rod.monitors.RodView`: a 3D view (orthographic, equal
    scales on the three axes), a side view (the vertical plane of its largest horizontal
    extent, see :func:`side_direction`) and the top view, each with equal scales; centreline
    coloured by arc length, red stripe along the material vector ``d1``."""
    s = np.linspace(v.s[0], v.s[-1], 600)
    R, q = v.pp("R")(s), v.pp("q")(s)
    d1 = directors_np(q / np.linalg.norm(q, axis=1)[:, None])[:, :, 0]
    width = 0.015 * v.length
    stripe = R + width * d1
    fig = plt.figure(figsize=(13, 4.8))
    ax = fig.add_subplot(1, 3, 1, projection="3d", proj_type="ortho")
    ax.scatter(R[:, 0], R[:, 1], R[:, 2], c=s, cmap="viridis", s=6, depthshade=False)
    ax.plot(R[:, 0], R[:, 1], R[:, 2], color="0.3", lw=3, alpha=0.35)
    ax.plot(stripe[:, 0], stripe[:, 1], stripe[:, 2], color="tab:red", lw=0.9)
    c, edge = _cube(np.vstack([R, stripe]))
    for setlim, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        setlim(c[k] - edge / 2, c[k] + edge / 2)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.set_title(f"{label}: n = {v.turns:.4g}")
    e = side_direction(R)
    views = (
        (
            R @ np.r_[e, 0.0],
            R[:, 2],
            stripe @ np.r_[e, 0.0],
            stripe[:, 2],
            f"along ({e[0]:.2f}, {e[1]:.2f}, 0)",
            "z",
            "side view",
        ),
        (R[:, 0], R[:, 1], stripe[:, 0], stripe[:, 1], "x", "y", "top view"),
    )
    for i, (hx, hy, sx, sy, xl, yl, title) in enumerate(views):
        a = fig.add_subplot(1, 3, 2 + i)
        a.scatter(hx, hy, c=s, cmap="viridis", s=3)
        a.plot(sx, sy, color="tab:red", lw=0.7)
        a.set_aspect("equal", adjustable="datalim")
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.set_title(f"{title} (red: material stripe d1)", fontsize=10)
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _draw_rod(v, label: str, out: Path) -> Path:
    fig = rod_figure(v, label)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_rod_run(run_dir: str | Path) -> list[Path]:
    """Response curves and 3D rods of a twisted-rod run folder.

    Parameters
    ----------
    run_dir
        A folder written by ``rodcont run`` (summary.json, branch CSVs, solutions/*.npz).

    Returns
    -------
    list of Path
        The PNG files written.
    """
    run_dir = Path(run_dir)
    summary_file = run_dir / "summary.json"
    if not summary_file.is_file():
        raise FileNotFoundError(f"no summary.json in {run_dir}: not a rodcont run folder")
    summary = json.loads(summary_file.read_text())
    files: list[Path] = []
    for y, ylabel, name in (
        ("extension", "extension z = Z/L", "rod_extension_vs_turns.png"),
        ("torque", "torque M·e_z  [K0/L]", "rod_torque_vs_turns.png"),
    ):
        p = _curve(run_dir, summary, y, ylabel, run_dir / name)
        if p is not None:
            files.append(p)
    try:
        views = rod_views(run_dir)
    except ValueError as e:
        log.info("no 3D pictures: %s", e)
        views = {}
    for label, v in views.items():
        files.append(_draw_rod(v, label, run_dir / f"rod_{label}.png"))
    if (summary["config"].get("contact") or {}).get("radius"):
        files += plot_contact_tubes(run_dir)
    for f in files:
        log.info("wrote %s", f)
    return files


def _half_centreline(p, samples: int = 800) -> tuple[np.ndarray, np.ndarray]:
    """Arc length and centreline of the half rod of a saved profile (any contact structure):
    R from the states where it is collocated, else by cumulative Simpson quadrature of d3."""
    s_all, R_all, off = [], [], 0.0
    for seg in p.segment_names:
        ell = p._segment(seg).length
        sig = np.linspace(0.0, 1.0, samples + 1)
        X = p.at_sigma(sig, seg)
        st = p.states(seg)
        if "Rx" in st:
            R = X[[st.index(k) for k in ("Rx", "Ry", "Rz")]].T
        else:
            q = X[[st.index(k) for k in ("q0", "q1", "q2", "q3")]].T
            t = directors_np(q)[:, :, 2]
            mid = directors_np(
                p.at_sigma(0.5 * (sig[1:] + sig[:-1]), seg)[
                    [st.index(k) for k in ("q0", "q1", "q2", "q3")]
                ].T
            )[:, :, 2]
            h = ell / samples
            inc = h / 6.0 * (t[:-1] + 4.0 * mid + t[1:])
            R = np.vstack([np.zeros(3), np.cumsum(inc, axis=0)])
            R += R_all[-1][-1] if R_all else 0.0
        s_all.append(off + ell * sig)
        R_all.append(R)
        off += ell
    return np.concatenate(s_all), np.concatenate(R_all)


def _tube(R: np.ndarray, radius: float, sides: int = 14) -> tuple[np.ndarray, ...]:
    """Surface arrays (X, Y, Z) of a tube of ``radius`` around the polyline ``R`` (frames by
    parallel transport of a normal, so that the surface does not twist)."""
    t = np.gradient(R, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    n = np.cross(t[0], [1.0, 0.0, 0.0] if abs(t[0][0]) < 0.9 else [0.0, 1.0, 0.0])
    normals = np.empty_like(R)
    for i in range(len(R)):
        n = n - (n @ t[i]) * t[i]
        n /= np.linalg.norm(n)
        normals[i] = n
    binormals = np.cross(t, normals)
    phi = np.linspace(0.0, 2.0 * np.pi, sides + 1)
    P = R[:, None, :] + radius * (
        np.cos(phi)[None, :, None] * normals[:, None, :]
        + np.sin(phi)[None, :, None] * binormals[:, None, :]
    )
    return P[..., 0], P[..., 1], P[..., 2]


def plot_contact_tubes(run_dir: str | Path) -> list[Path]:
    """The rod at every labelled point of a self-contact run drawn as a tube of the contact
    radius ρ (``rod_tube_<LABEL>.png``, equal axis scales), the whole rod rebuilt from the
    computed half by the π rotation, contact points marked.

    Parameters
    ----------
    run_dir
        A run folder of a scene with a ``contact`` section.

    Returns
    -------
    list of Path
        The PNG files written.
    """
    from ..profiles import load_profile
    from .symmetry import mirror_half_rod

    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    rod = summary["config"].get("rod", {})
    radius = summary["config"]["contact"]["radius"] / (rod.get("length") or 1.0)
    files = []
    for f in sorted((run_dir / "solutions").glob("*.npz")):
        p = load_profile(f)
        if "turns" not in p.params:
            continue
        n = p.params["turns"]
        s, R = _half_centreline(p)
        sm, mir = mirror_half_rod(n, 2.0 * R[-1, 2], 1.0, s, {"R": R})
        full = np.vstack([R, mir["R"][::-1][1:]])
        sfull = np.concatenate([s, sm[::-1][1:]])
        fig = plt.figure(figsize=(6, 7))
        ax = fig.add_subplot(projection="3d")
        X, Y, Z = _tube(full, radius)
        colors = plt.cm.viridis(np.repeat(sfull[:, None], X.shape[1], axis=1))
        ax.plot_surface(
            X,
            Y,
            Z,
            facecolors=colors,
            linewidth=0,
            antialiased=False,
            shade=True,
            rstride=1,
            cstride=1,
        )
        k = sum(1 for key in p.params if key.startswith("contact_s"))
        for i in range(1, k + 1):
            si = p.params[f"contact_s{i}"]
            for sc in (si, 1.0 - si):
                c = full[np.argmin(np.abs(sfull - sc))]
                ax.scatter(*c, color="tab:red", s=30, depthshade=False)
        span = max(np.ptp(full, axis=0).max(), 1e-3) / 2 + radius
        mid = 0.5 * (full.max(axis=0) + full.min(axis=0))
        ax.set_xlim(mid[0] - span, mid[0] + span)
        ax.set_ylim(mid[1] - span, mid[1] + span)
        ax.set_zlim(mid[2] - span, mid[2] + span)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.set_title(f"{f.stem}: n = {n:.4g}, {k} contact point(s) (red), tube radius ρ")
        out = run_dir / f"rod_tube_{f.stem}.png"
        fig.tight_layout()
        fig.savefig(out, dpi=110)
        plt.close(fig)
        files.append(out)
    return files
