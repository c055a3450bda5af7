"""Monitors of the twisted-rod scenes, computed from a :class:`~rodcont.solution.Solution`.

Every monitor works on a :class:`RodView`: the whole rod ``s ∈ [0, L]`` as nodal data that
represent the collocation polynomials exactly (``NCOL + 1`` equispaced nodes per mesh interval,
shared ends; for the half rod the second half is the π-rotation image, built with
:func:`rodcont.rod.symmetry.mirror_half_rod`). The view is computed once per solution and cached
on it.

At every point: ``extension`` (Z/L), ``torque`` (axial moment ``M·e_z`` at the clamps),
``twist`` (Tw from the frame), ``writhe`` (Fuller relative to ``e_z``), ``fuller_margin``
(``min(1 + t·e_z)``), ``fuller_valid`` (1 or 0), ``link_defect`` (``n − Tw − Wr_F``: 0 where
Fuller is valid, ±2 after the tangent has passed ``−e_z``), ``energy``, ``hamiltonian`` and
``hamiltonian_spread`` (max − min along the rod), ``quat_norm_error`` (max ||q| − 1|),
``twist_moment_residual`` (isotropic: max |M·t − K3 τ̄|, τ̄ = 2π Tw / L from the frame),
``mirror_distance``. At labelled points: ``writhe_gauss`` (Gauss double integral of the
centreline closed along the axis) and ``link_defect_gauss`` (``n − Tw − Wr_G``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import PPoly

from ..bvp import BVP
from .model import STATES, body_moment, directors_np
from .symmetry import mirror_half_rod
from .writhe import Centreline, fuller_writhe, gauss_legendre, gauss_writhe

log = logging.getLogger(__name__)

FULLER_THRESHOLD = 1e-2
"""``fuller_valid`` needs ``min(1 + t·e_z)`` above this: closer to ``−e_z`` the integrand is
so peaked that the collocation data no longer resolve it (measured: ``|n − Tw − Wr_F|`` grows
from 1e-10 at a margin 5e-3 to 1e-3 at 1e-4 on NTST = 20, NCOL = 4), and at 0 it jumps by 2."""


def fast_field(s: np.ndarray, values: np.ndarray, degree: int) -> PPoly:
    """:func:`rodcont.rod.writhe.piecewise_field` for pieces of equispaced nodes, vectorised.

    The nodes of a collocation sample (``NCOL + 1`` equispaced nodes per interval, shared ends)
    make every piece's Vandermonde matrix the same up to the scaling by ``h``: one inverse
    serves all pieces (the general routine solves one system per piece).
    """
    s = np.asarray(s, float)
    Y = np.asarray(values, float)
    if Y.ndim == 1:
        Y = Y[:, None]
    p = int(degree)
    K = (len(s) - 1) // p
    if K * p != len(s) - 1:
        raise ValueError(f"{len(s)} nodes do not form pieces of degree {p}")
    Vinv = _VINV.get(p)
    if Vinv is None:
        Vinv = _VINV[p] = np.linalg.inv(np.vander(np.linspace(0, 1, p + 1), p + 1))
    idx = np.arange(K)[:, None] * p + np.arange(p + 1)[None, :]  # (K, p+1)
    h = s[idx[:, -1]] - s[idx[:, 0]]
    coef = np.einsum("ij,kjd->ikd", Vinv, Y[idx])  # (p+1, K, d), highest power first
    coef /= h[None, :, None] ** np.arange(p, -1, -1)[:, None, None]
    return PPoly(coef, s[::p].copy(), extrapolate=True)


_VINV: dict[int, np.ndarray] = {}


@dataclass
class RodView:
    """The whole rod of one solution as nodal data (degree ``degree`` pieces, shared ends).

    Attributes
    ----------
    s
        Arc length ``(N,)`` on ``[0, L]``.
    R, t, M, F
        ``(N, 3)``: centreline, tangent ``d3``, moment, force.
    q
        ``(N, 4)`` frame quaternion.
    degree
        Polynomial degree of the pieces (NCOL).
    turns, length
        ``n`` and ``L``.
    K
        ``(K1, K2, K3)``.
    """

    s: np.ndarray
    R: np.ndarray
    t: np.ndarray
    q: np.ndarray
    M: np.ndarray
    F: np.ndarray
    degree: int
    turns: float
    length: float
    K: tuple[float, float, float]

    def __post_init__(self) -> None:
        self._pp: dict[str, PPoly] = {}

    def pp(self, name: str) -> PPoly:
        """Piecewise polynomial of a nodal field (cached)."""
        if name not in self._pp:
            self._pp[name] = fast_field(self.s, getattr(self, name), self.degree)
        return self._pp[name]

    def body_moment(self) -> np.ndarray:
        return body_moment(self.q, self.M)

    def centreline(self) -> Centreline:
        return Centreline(self.pp("R"), self.pp("t"))


@dataclass
class Layout:
    """How the rod is laid out in the BVP (set by the scene).

    ``formulation`` is ``"half"`` (one segment on [0, L/2]), ``"full"`` (one segment) or
    ``"full2"`` (two segments [0, L/2], [L/2, L] with a phase condition).
    ``force(params, segment_index) -> (3,)`` gives the constant force of a segment.
    """

    formulation: str
    force: Any
    stiffness: Any  # params -> (K1, K2, K3)
    length: float = 1.0


def _segment_nodes(sol, si: int) -> tuple[np.ndarray, np.ndarray]:
    sig, X = sol.sample_segment(si, per_interval=sol.coll.ncol)
    seg = sol.coll.bvp.segments[si]
    return sig * sol.length(seg.name), X


def view(sol, lay: Layout) -> RodView:
    """The (cached) :class:`RodView` of a solution."""
    cached = getattr(sol, "_rod_view", None)
    if cached is not None:
        return cached
    p = sol.params
    n = p["turns"]
    L = lay.length
    idx = {k: i for i, k in enumerate(STATES)}

    def fields(X):
        return {"R": X[:, 0:3], "q": X[:, 3:7], "M": X[:, 7:10]}

    if lay.formulation == "half":
        s, X = _segment_nodes(sol, 0)
        f = fields(X)
        Z = 2.0 * X[-1, idx["z"]]
        Fh = np.asarray(lay.force(p, 0), float)
        sm, mir = mirror_half_rod(n, Z, L, s, f)
        s_all = np.concatenate([s, sm[::-1][1:]])
        f_all = {k: np.concatenate([f[k], mir[k][::-1][1:]]) for k in f}
        F_all = np.tile(Fh, (len(s_all), 1))
    elif lay.formulation in ("full", "full2"):
        parts_s, parts_f, parts_F = [], [], []
        for si in range(len(sol.coll.bvp.segments)):
            s, X = _segment_nodes(sol, si)
            if si > 0:
                s = s + parts_s[-1][-1]
            f = fields(X)
            F = np.tile(np.asarray(lay.force(p, si), float), (len(s), 1))
            if si > 0:  # shared junction node
                s, f, F = s[1:], {k: v[1:] for k, v in f.items()}, F[1:]
            parts_s.append(s)
            parts_f.append(f)
            parts_F.append(F)
        s_all = np.concatenate(parts_s)
        f_all = {k: np.concatenate([pf[k] for pf in parts_f]) for k in parts_f[0]}
        F_all = np.concatenate(parts_F)
    else:
        raise ValueError(f"unknown formulation {lay.formulation!r}")
    D = directors_np(f_all["q"])
    v = RodView(s_all, f_all["R"], D[:, :, 2], f_all["q"], f_all["M"], F_all, sol.coll.ncol,
                n, L, tuple(float(k) for k in lay.stiffness(p)))
    sol._rod_view = v
    return v


# ------------------------------------------------------------------------------------------
# the quantities
def extension(v: RodView) -> float:
    """``z = Z/L``."""
    return float(v.R[-1, 2] - v.R[0, 2]) / v.length


def torque(v: RodView) -> float:
    """Axial moment at the clamp ``s = 0`` (equal at both clamps: ``(M + R×F)·e_z`` const)."""
    return float(v.M[0, 2])


def twist(v: RodView) -> float:
    """``Tw = (1/2π) ∫ u3 ds`` from the frame quaternion, ``u3 = 2 (q0 q3' − q3 q0' + q2 q1' −
    q1 q2') / |q|²`` (the formula of :func:`rodcont.rod.writhe.twist_from_quaternion`, on the
    collocation polynomials)."""
    qp = v.pp("q")
    x, w = _gauss_nodes(v)
    Q, dQ = qp(x), qp(x, 1)
    u3 = 2.0 * (Q[:, 0] * dQ[:, 3] - Q[:, 3] * dQ[:, 0] + Q[:, 2] * dQ[:, 1]
                - Q[:, 1] * dQ[:, 2]) / np.sum(Q * Q, axis=1)
    return float(w @ u3) / (2.0 * np.pi)


def fuller(v: RodView):
    """Fuller's writhe w.r.t. ``e_z`` with its validity diagnostic (``FullerWrithe``)."""
    return fuller_writhe(v.centreline(), threshold=FULLER_THRESHOLD)


def gauss(v: RodView, partner_distance: float | None = None, max_points: int = 64) -> float:
    """Gauss double-integral writhe of the centreline closed along ``±e_z``.

    The kernel peaks like ``1/d²`` where two strands come within ``d`` of each other, so the
    number of Gauss points per piece is ``max(12, 2p + 4, 5 h / d)`` (``h`` the longest piece,
    ``d`` the partner distance if given), at most ``max_points``. Measured on the buckled rod
    (pieces ``h = 1/60``): 12 points give 1e-10 while ``d > 0.05``, but 1e-3 at ``d = 2e-3``,
    where 48 points give 4e-9. Below ``d ≈ 1e-3`` the cap limits the accuracy (1e-7 … 1e-3).
    """
    nq = max(12, 2 * v.degree + 4)
    if partner_distance is not None and np.isfinite(partner_distance) and partner_distance != 0:
        h = float(np.max(np.diff(v.pp("R").x)))
        nq = max(nq, int(np.ceil(5 * h / abs(partner_distance))))
    return gauss_writhe(v.centreline(), closure="axis", nq=min(nq, max_points))


def _gauss_nodes(v: RodView, extra: int = 2) -> tuple[np.ndarray, np.ndarray]:
    xg, wg = gauss_legendre(v.degree + extra)
    br = v.pp("q").x
    a, b = br[:-1], br[1:]
    x = (0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * xg[None, :]).ravel()
    return x, (0.5 * (b - a)[:, None] * wg[None, :]).ravel()


def energy(v: RodView) -> float:
    """Elastic energy ``½ ∫ m·K⁻¹m ds`` (Gauss rule of order 2(p+2) on every piece)."""
    x, w = _gauss_nodes(v)
    m = body_moment(v.pp("q")(x), v.pp("M")(x))
    return float(w @ (0.5 * np.sum(m * m / np.asarray(v.K)[None, :], axis=1)))


def hamiltonian(v: RodView) -> np.ndarray:
    """``H(s) = ½ m·K⁻¹m + F·t`` at the nodes."""
    m = v.body_moment()
    return 0.5 * np.sum(m * m / np.asarray(v.K)[None, :], axis=1) + np.sum(v.F * v.t, axis=1)


def twist_moment_residual(v: RodView, tw: float) -> float:
    """``max |M·t − K3 τ̄|`` with ``τ̄ = 2π Tw / L`` (isotropic rods: ``M·t`` is constant)."""
    mt = np.sum(v.M * v.t, axis=1)
    return float(np.max(np.abs(mt - v.K[2] * 2 * np.pi * tw / v.length)))


def mirror_distance(v: RodView, samples: int = 600) -> float:
    """Smallest interior local minimum of the partner distance ``|R(s) − R(L − s)|``, signed.

    Partners ``s`` and ``L − s`` meet trivially at the apex ``s = L/2``, where the distance
    grows linearly away from 0; only strict local minima inside ``(0, L/2)`` count (the apex
    end of the sampled interval never qualifies). Each sampled minimum is refined by Newton on
    ``w·w' = 0``. The sign is that of ``w·(t(s) × t(L−s))``, ``w = R(s) − R(L − s)``: the
    signed distance of the two strands, which changes sign when the rod passes through itself
    (positive before, for the overwound rod). NaN when there is no interior minimum (no neck).
    """
    Rp, tp = v.pp("R"), v.pp("t")
    L = v.length
    sg = np.linspace(0.0, 0.5 * L, samples + 1)[:-1]
    w = Rp(sg) - Rp(L - sg)
    dd = np.sum(w * w, axis=1)
    i = np.flatnonzero((dd[1:-1] < dd[:-2]) & (dd[1:-1] <= dd[2:])) + 1
    if i.size == 0:
        return float("nan")
    s = sg[i].copy()
    lo, hi = sg[i - 1], sg[i + 1]
    for _ in range(30):  # Newton on g = w.w' (w' = R'(s) + R'(L - s)), kept in the bracket
        w, dw = Rp(s) - Rp(L - s), Rp(s, 1) + Rp(L - s, 1)
        ddw = Rp(s, 2) - Rp(L - s, 2)
        g = np.sum(w * dw, axis=1)
        dg = np.sum(dw * dw, axis=1) + np.sum(w * ddw, axis=1)
        step = np.where(dg > 0, g / np.where(dg > 0, dg, 1.0), 0.0)
        s_new = np.clip(s - step, lo, hi)
        if np.max(np.abs(s_new - s)) < 1e-14 * L:
            s = s_new
            break
        s = s_new
    w = Rp(s) - Rp(L - s)
    d = np.sqrt(np.sum(w * w, axis=1))
    k = int(np.argmin(d))
    chi = float(np.dot(w[k], np.cross(tp(s[k]), tp(L - s[k]))))
    return float(d[k]) * (1.0 if chi >= 0 else -1.0)


# ------------------------------------------------------------------------------------------
def add_rod_monitors(prob: BVP, lay: Layout, isotropic: bool, scales=None) -> None:
    """Register the monitors of a 3D rod scene on ``prob``.

    Parameters
    ----------
    prob
        The problem.
    lay
        Its layout.
    isotropic
        Adds ``twist_moment_residual`` (only meaningful for ``K1 = K2``).
    scales
        :class:`rodcont.rod.units.Scales`; when not trivial, user-unit monitors are added.
    """

    def V(sol):
        return view(sol, lay)

    def cached(sol, key, fn):
        c = sol.__dict__.setdefault("_rod_cache", {})
        if key not in c:
            c[key] = fn(V(sol))
        return c[key]

    def fw(sol):
        return cached(sol, "fuller", fuller)

    def tw(sol):
        return cached(sol, "twist", twist)

    prob.add_monitor("extension", lambda sol: extension(V(sol)))
    prob.add_monitor("torque", lambda sol: torque(V(sol)))
    prob.add_monitor("twist", tw)
    prob.add_monitor("writhe", lambda sol: fw(sol).writhe)
    prob.add_monitor("fuller_margin", lambda sol: fw(sol).min_one_plus_cos)
    prob.add_monitor("fuller_valid", lambda sol: float(fw(sol).valid))
    prob.add_monitor("link_defect",
                     lambda sol: sol.params["turns"] - tw(sol) - fw(sol).writhe)
    prob.add_monitor("energy", lambda sol: energy(V(sol)))
    prob.add_monitor("hamiltonian", lambda sol: float(hamiltonian(V(sol))[0]))
    prob.add_monitor("hamiltonian_spread", lambda sol: float(np.ptp(hamiltonian(V(sol)))))
    prob.add_monitor("quat_norm_error",
                     lambda sol: float(np.max(np.abs(np.linalg.norm(V(sol).q, axis=1) - 1))))
    if isotropic:
        prob.add_monitor("twist_moment_residual",
                         lambda sol: twist_moment_residual(V(sol), tw(sol)))
    prob.add_monitor("mirror_distance", lambda sol: cached(sol, "mirror", mirror_distance))
    def wg(sol):
        md = cached(sol, "mirror", mirror_distance)
        return cached(sol, "gauss", lambda v: gauss(v, md))

    prob.add_monitor("writhe_gauss", wg, at_labels_only=True)
    prob.add_monitor("link_defect_gauss", lambda sol: sol.params["turns"] - tw(sol) - wg(sol),
                     at_labels_only=True)
    if scales is not None and not scales.trivial:
        suffix = {"length": "_nm", "moment": "_pN_nm"} if scales.system == "physical" else \
            {"length": "_user", "moment": "_user"}
        prob.add_monitor("end_to_end" + suffix["length"],
                         lambda sol: extension(V(sol)) * scales.length)
        prob.add_monitor("torque" + suffix["moment"],
                         lambda sol: torque(V(sol)) * scales.moment)
        prob.add_monitor("energy" + suffix["moment"],
                         lambda sol: energy(V(sol)) * scales.moment)
        if scales.system == "physical" and scales.kT is not None:
            prob.add_monitor("energy_kT",
                             lambda sol: energy(V(sol)) * scales.moment / scales.kT)
