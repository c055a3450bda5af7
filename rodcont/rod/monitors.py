"""Monitors of the twisted-rod scenes, computed from a :class:`~rodcont.solution.Solution`.

Every monitor works on a :class:`RodView`: the rod as nodal data that represent the
collocation polynomials exactly (``NCOL + 1`` equispaced nodes per mesh interval, shared ends),
the centreline recovered by the collocation's own quadrature of the tangent. On the full rods
the view is the whole rod ``s ∈ [0, L]``; the half rod's per-point monitors use its computed
half ``[0, L/2]`` (:func:`half_view`: by the π-rotation symmetry the integrals are twice the
half's, the rest equal), and only the Gauss writhe at labelled points builds the whole rod,
the second half as the π-rotation image (:func:`rodcont.rod.symmetry.mirror_half_rod`). Views
are computed once per solution and cached on it.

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

from bisect import bisect_right
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from typing import Any

import numpy as np
from scipy.interpolate import PPoly
from scipy.sparse import csr_array

from ..bvp import BVP
from .kernel import KernelResult, kernel, node_weights
from .model import body_moment, directors_np
from .symmetry import mirror_half_rod, symmetry_axis
from .writhe import (
    Centreline,
    FullerWrithe,
    fuller_writhe_sampled,
    gauss_legendre,
    gauss_writhe,
)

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
    idx = np.arange(K)[:, None] * p + np.arange(p + 1)[None, :]  # (K, p+1)
    h = s[idx[:, -1]] - s[idx[:, 0]]
    coef = np.einsum("ij,kjd->ikd", node_weights(p)[0], Y[idx])  # (p+1, K, d), highest first
    coef /= h[None, :, None] ** np.arange(p, -1, -1)[:, None, None]
    return PPoly(coef, s[::p].copy(), extrapolate=True)


class PieceGrid:
    """Per-mesh quantities of the pieces of a :class:`RodView`: breaks, evaluation weights.

    Shared by every solution on the same mesh (see :func:`piece_grid`), so the piece lookup and
    the interpolation weights at the fixed evaluation points (Gauss rules, the samples of
    :func:`mirror_distance`) are computed once per mesh, not at every continuation point.
    Weights ``B`` of shape ``(r + 1, n, p + 1)`` with piece indices ``j`` (``(n,)``) give the
    values and first ``r`` derivatives at ``n`` points: ``B[k, a] @ (nodal values of piece
    j[a])`` (:meth:`RodView.at`); for the fixed point sets they are assembled once into a
    sparse operator on all nodal values (:meth:`RodView.apply`).

    Parameters
    ----------
    s
        Arc-length nodes ``(K p + 1,)``: ``K`` pieces of ``p + 1`` equispaced nodes, shared ends.
    degree
        ``p``.
    """

    def __init__(self, s: np.ndarray, degree: int):
        self.degree = p = int(degree)
        K = (len(s) - 1) // p
        if K * p != len(s) - 1:
            raise ValueError(f"{len(s)} nodes do not form pieces of degree {p}")
        self.nodes = len(s)
        self.breaks = np.array(s[::p], float)
        self.h = np.diff(self.breaks)
        self.index = np.arange(K)[:, None] * p + np.arange(p + 1)[None, :]  # nodes of each piece
        self.scale = self.h[None, :] ** -np.arange(3.0)[:, None]  # d/ds = h⁻¹ d/dτ, (3, K)
        self.break_list, self.h_list = self.breaks.tolist(), self.h.tolist()  # scalar lookups
        self._memo: dict[tuple, Any] = {}

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Piece indices ``j`` and powers ``(τ^p, …, τ, 1)`` of the local coordinates at
        arbitrary points ``x`` (as ``PPoly``: a break belongs to the piece on its right, the
        end pieces extrapolate): the argument of :meth:`RodView.at`."""
        # np.minimum/np.maximum: np.clip costs ~10 us a call, as much as the rest together
        j = np.minimum(
            np.maximum(np.searchsorted(self.breaks, x, side="right") - 1, 0), self.h.size - 1
        )
        tau = (x - self.breaks[j]) / self.h[j]
        V = np.empty((tau.size, self.degree + 1))  # powers by products: a third of pow's cost
        V[:, -1] = 1.0
        for k in range(self.degree - 1, -1, -1):
            np.multiply(V[:, k + 1], tau, out=V[:, k])
        return j, V

    def operator(self, x: np.ndarray, nu: int = 0) -> csr_array:
        """Values and first ``nu`` arc-length derivatives at ``x`` as one sparse matrix
        ``((nu + 1) n, nodes)`` on the nodal values: for hundreds of points a sparse product
        beats gathering the nodal values of every point's piece."""
        j, V = self.locate(x)
        B = V[None] @ node_weights(self.degree)[: nu + 1]
        if nu:  # the values' scale is 1
            B[1:] *= self.scale[1 : nu + 1, j, None]
        cols = np.broadcast_to(self.index[j], B.shape).ravel()
        rows = np.arange(0, B.size + 1, B.shape[-1])
        return csr_array((B.ravel(), cols, rows), shape=(B.size // B.shape[-1], self.nodes))

    def gauss(self, nq: int) -> tuple[np.ndarray, np.ndarray, csr_array]:
        """Gauss–Legendre rule with ``nq`` nodes on every piece: nodes, weights and the
        :meth:`operator` of values and first derivatives there (cached)."""
        key = ("gauss", nq)
        if key not in self._memo:
            xg, wg = gauss_legendre(nq)
            a, b = self.breaks[:-1], self.breaks[1:]
            x = (0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * xg[None, :]).ravel()
            w = (0.5 * (b - a)[:, None] * wg[None, :]).ravel()
            self._memo[key] = x, w, self.operator(x, 1)
        return self._memo[key]

    def mirror_samples(
        self, length: float, samples: int, partners: bool = True
    ) -> tuple[np.ndarray, csr_array]:
        """``sg = linspace(0, L/2, samples + 1)[:-1]`` and the :meth:`operator` of values at
        ``[sg, L − sg]`` (at ``sg`` alone without ``partners``; cached)."""
        key = ("mirror", length, samples, partners)
        if key not in self._memo:
            sg = np.linspace(0.0, 0.5 * length, samples + 1)[:-1]
            x = np.concatenate([sg, length - sg]) if partners else sg
            self._memo[key] = sg, self.operator(x)
        return self._memo[key]


@lru_cache(maxsize=16)
def _grid_from_bytes(s: bytes, degree: int) -> PieceGrid:
    return PieceGrid(np.frombuffer(s), degree)


def piece_grid(s: np.ndarray, degree: int) -> PieceGrid:
    """The :class:`PieceGrid` of the nodes ``s``, cached on their values (the mesh changes only
    when it is adapted, so consecutive continuation points share one)."""
    return _grid_from_bytes(np.ascontiguousarray(s, float).tobytes(), int(degree))


@dataclass
class RodView:
    """The whole rod of one solution as nodal data (degree ``degree`` pieces, shared ends).

    Attributes
    ----------
    s
        Arc length ``(N,)`` (on ``[0, L]``, or ``[0, L/2]`` for :func:`half_view`).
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
    frames
        ``(N, 3, 3)`` directors at the nodes if known (the view computes them for ``t``).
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
    frames: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._pp: dict[str, PPoly] = {}
        self._coef: dict[str, np.ndarray] = {}
        self._gauss: dict[tuple[str, int], np.ndarray] = {}

    def pp(self, name: str) -> PPoly:
        """Piecewise polynomial of a nodal field (cached)."""
        if name not in self._pp:
            self._pp[name] = fast_field(self.s, getattr(self, name), self.degree)
        return self._pp[name]

    @cached_property
    def grid(self) -> PieceGrid:
        """Breaks and evaluation weights of the pieces (shared by the solutions on one mesh)."""
        return piece_grid(self.s, self.degree)

    def at(self, name: str, loc: tuple[np.ndarray, np.ndarray], nu: int = 0) -> np.ndarray:
        """A nodal field and its first ``nu`` derivatives at the points of ``loc`` from
        :meth:`PieceGrid.locate`: ``(nu + 1, n, d)``.

        The same polynomials as :meth:`pp`, evaluated without building a ``PPoly`` (whose
        construction and calls cost more than the arithmetic at every continuation point).
        """
        if name not in self._coef:  # (3, K, p+1, d): τ-monomials of the field, d/ds, d²/ds²
            Y = getattr(self, name)[self.grid.index]
            self._coef[name] = (node_weights(self.degree)[:, None] @ Y) * self.grid.scale[
                :, :, None, None
            ]
        j, V = loc
        return np.einsum("nk,rnkd->rnd", V, self._coef[name][: nu + 1, j])

    def piece(self, name: str, j: int) -> list:
        """Monomial coefficients (highest power of τ first) of a field on piece ``j``, as
        nested lists ``[power][component]`` (cached): for evaluation at a few points in plain
        Python, where numpy's per-call cost would dominate (only the pieces asked for are
        converted: a refinement visits one or two)."""
        key = (name, j)
        rows = self._coef.get(key)
        if rows is None:
            Y = getattr(self, name)[self.grid.index[j]]  # (p + 1, d)
            rows = self._coef[key] = (node_weights(self.degree)[0] @ Y).tolist()
        return rows

    def scalar_at(self, name: str, s: float, nu: int) -> list:
        """A field and its first ``nu ≤ 2`` s-derivatives at one point ``s`` in plain Python
        (pieces as :meth:`PieceGrid.locate`: a break belongs to the piece on its right, the
        end pieces extrapolate): ``[value, d/ds, d²/ds²][: nu + 1]``, each a list."""
        g = self.grid
        j = min(max(bisect_right(g.break_list, s) - 1, 0), len(g.h_list) - 1)
        h = g.h_list[j]
        tau = (s - g.break_list[j]) / h
        rows = self.piece(name, j)
        d = len(rows[0])
        v, d1, d2 = [0.0] * d, [0.0] * d, [0.0] * d
        for c in rows:  # Horner, with the derivatives
            for k in range(d):
                if nu > 1:
                    d2[k] = d2[k] * tau + 2.0 * d1[k]
                if nu > 0:
                    d1[k] = d1[k] * tau + v[k]
                v[k] = v[k] * tau + c[k]
        out = [v]
        if nu > 0:
            out.append([x / h for x in d1])
        if nu > 1:
            out.append([x / (h * h) for x in d2])
        return out

    def apply(self, name: str, op: csr_array, nu: int) -> np.ndarray:
        """A nodal field and its first ``nu`` derivatives by an operator of
        :meth:`PieceGrid.operator`: ``(nu + 1, n, d)``."""
        Y = getattr(self, name)
        return (op @ Y).reshape(nu + 1, -1, Y.shape[1])

    def at_gauss(self, name: str, nq: int) -> np.ndarray:
        """A field and its first derivative at the ``nq``-point Gauss nodes of every piece
        (``(2, K nq, d)``, cached: twist and energy share ``q``)."""
        key = (name, nq)
        if key not in self._gauss:
            self._gauss[key] = self.apply(name, self.grid.gauss(nq)[2], 1)
        return self._gauss[key]

    def body_moment(self) -> np.ndarray:
        """Body components ``m_i = M·d_i`` at the nodes."""
        if self.frames is None:
            return body_moment(self.q, self.M)
        return (self.M[:, None, :] @ self.frames)[:, 0]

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


def _segment_fields(sol, si: int, start: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Arc length and the fields R, q, M at the sample nodes of segment ``si``; R (which the
    rod scenes do not collocate) recovered by :func:`_centreline_coefficients` from its value
    ``start`` at the segment's start."""
    sig, X = sol.sample_segment(si, per_interval=sol.coll.ncol)
    seg = sol.coll.bvp.segments[si]
    col = {k: i for i, k in enumerate(seg.states)}
    f = {
        "q": X[:, [col[k] for k in ("q0", "q1", "q2", "q3")]],
        "M": X[:, [col[k] for k in ("Mx", "My", "Mz")]],
        "R": sol.sample_coefficients(_centreline_coefficients(sol, si, start), sol.coll.ncol),
    }
    return sig * sol.length(seg.name), f


def _centreline_coefficients(sol, si: int, start=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Interval values (NTST, m + 1, 3) of R = start + ∫ d3 ds on segment ``si``: exactly what
    collocating R' = d3 gives (mesh values by the Gauss weights, stage values by the Butcher
    matrix, both applied to d3 at the stages): the integral constraints on R are evaluated by
    the same rule."""
    coll = sol.coll
    _, Xs = coll.unpack(sol.u, si)
    col = {k: i for i, k in enumerate(coll.bvp.segments[si].states)}
    q = Xs[..., [col[k] for k in ("q0", "q1", "q2", "q3")]]
    d3 = directors_np(q.reshape(-1, 4))[:, :, 2].reshape(*q.shape[:2], 3)  # (NTST, m, 3)
    h = np.diff(coll.segment_mesh(sol.mesh, si)) * sol.length(coll.bvp.segments[si].name)
    B = coll.basis
    R = np.empty((len(h) + 1, 3))
    R[0] = start
    np.cumsum(h[:, None] * np.einsum("k,jkn->jn", B.b, d3), axis=0, out=R[1:])
    R[1:] += R[0]
    stages = R[:-1, None, :] + h[:, None, None] * np.einsum("kl,jln->jkn", B.A, d3)
    return np.concatenate([R[:-1, None, :], stages], axis=1)


def compiled(sol, lay: Layout) -> KernelResult | None:
    """The (cached) :class:`~rodcont.rod.kernel.KernelResult` of a one-segment solution (half
    rod, full rod); None for the two-segment full rod, whose monitors stay in numpy."""
    if len(sol.coll.bvp.segments) != 1:
        return None
    cached = sol.cache.get("rod_kernel")
    if cached is None:
        p = sol.params
        k = kernel(sol.coll, half=lay.formulation == "half")
        cached = k(
            sol.u,
            sol.mesh,
            sol.length(sol.coll.bvp.segments[0].name),
            np.asarray(lay.stiffness(p), float),
            np.asarray(lay.force(p, 0), float),
            symmetry_axis(p["turns"]),
        )
        sol.cache["rod_kernel"] = cached
    return cached


def _segment_view(sol, lay: Layout, kr: KernelResult) -> RodView:
    """The :class:`RodView` of a one-segment solution from its compiled nodal fields."""
    p = sol.params
    F = np.broadcast_to(np.asarray(lay.force(p, 0), float), kr.R.shape)  # constant
    return RodView(
        kr.s,
        kr.R,
        kr.t,
        kr.q,
        kr.M,
        F,
        sol.coll.ncol,
        p["turns"],
        lay.length,
        tuple(float(k) for k in lay.stiffness(p)),
    )


def view(sol, lay: Layout, numpy: bool = False) -> RodView:
    """The (cached) :class:`RodView` of a solution; with ``numpy``, computed anew by numpy
    from the solution's polynomials (the reference of the compiled fields)."""
    cached = sol.cache.get("rod_view")
    if cached is not None and not numpy:
        return cached
    p = sol.params
    n = p["turns"]
    L = lay.length
    kr = compiled(sol, lay) if lay.formulation == "full" and not numpy else None
    if kr is not None:
        v = sol.cache["rod_view"] = _segment_view(sol, lay, kr)
        return v
    if lay.formulation == "half":
        h = half_view(sol, lay, numpy)
        s, f = h.s, {"R": h.R, "q": h.q, "M": h.M}
        Z = 2.0 * f["R"][-1, 2]
        sm, mir = mirror_half_rod(n, Z, L, s, {**f, "F": h.F})
        s_all = np.concatenate([s, sm[::-1][1:]])
        f_all = {k: np.concatenate([f[k], mir[k][::-1][1:]]) for k in f}
        F_all = np.concatenate([h.F, mir["F"][::-1][1:]])
    elif lay.formulation in ("full", "full2"):
        parts_s, parts_f, parts_F = [], [], []
        for si in range(len(sol.coll.bvp.segments)):
            s, f = _segment_fields(sol, si, parts_f[-1]["R"][-1] if si else np.zeros(3))
            if si > 0:
                s = s + parts_s[-1][-1]
            F = np.repeat(np.asarray(lay.force(p, si), float)[None, :], len(s), axis=0)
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
    v = RodView(
        s_all,
        f_all["R"],
        D[:, :, 2],
        f_all["q"],
        f_all["M"],
        F_all,
        sol.coll.ncol,
        n,
        L,
        tuple(float(k) for k in lay.stiffness(p)),
        D,
    )
    if not numpy:
        sol.cache["rod_view"] = v
    return v


def half_view(sol, lay: Layout, numpy: bool = False) -> RodView:
    """The (cached) :class:`RodView` of the computed half ``[0, L/2]`` of a half-rod solution
    (``length`` is L: the whole rod's), from the compiled fields; with ``numpy``, computed
    anew by numpy (the reference)."""
    if len(sol.coll.bvp.segments) > 1:  # a contact structure: segments with R collocated
        cached = sol.cache.get("rod_half_view")
        if cached is None:
            cached = sol.cache["rod_half_view"] = _segments_view(sol, lay)
        return cached
    if not numpy:
        cached = sol.cache.get("rod_half_view")
        if cached is None:
            cached = sol.cache["rod_half_view"] = _segment_view(sol, lay, compiled(sol, lay))
        return cached
    p = sol.params
    s, f = _segment_fields(sol, 0, np.zeros(3))
    F = np.repeat(np.asarray(lay.force(p, 0), float)[None, :], len(s), axis=0)
    D = directors_np(f["q"])
    return RodView(
        s,
        f["R"],
        D[:, :, 2],
        f["q"],
        f["M"],
        F,
        sol.coll.ncol,
        p["turns"],
        lay.length,
        tuple(float(k) for k in lay.stiffness(p)),
        D,
    )


def _segments_view(sol, lay: Layout) -> RodView:
    """The :class:`RodView` of a half rod split into segments (the contact structures of
    :mod:`rodcont.rod.contact`), whose states include the collocated centreline
    ``Rx, Ry, Rz``: the segments' nodes in order, the shared junction nodes once (q, M, R are
    continuous there; F, constant on each segment, is the left segment's at a junction)."""
    p = sol.params
    parts_s, parts_X, parts_F = [], [], []
    s0 = 0.0
    for si, seg in enumerate(sol.coll.bvp.segments):
        sig, X = sol.sample_segment(si, per_interval=sol.coll.ncol)
        col = [
            seg.states.index(k)
            for k in ("Rx", "Ry", "Rz", "q0", "q1", "q2", "q3", "Mx", "My", "Mz")
        ]
        ell = sol.length(seg.name)
        s, X = s0 + sig * ell, X[:, col]
        F = np.repeat(np.asarray(lay.force(p, si), float)[None, :], len(s), axis=0)
        if si > 0:
            s, X, F = s[1:], X[1:], F[1:]
        parts_s.append(s)
        parts_X.append(X)
        parts_F.append(F)
        s0 += ell
    X = np.concatenate(parts_X)
    D = directors_np(X[:, 3:7])
    return RodView(
        np.concatenate(parts_s),
        X[:, :3],
        D[:, :, 2],
        X[:, 3:7],
        X[:, 7:],
        np.concatenate(parts_F),
        sol.coll.ncol,
        p["turns"],
        lay.length,
        tuple(float(k) for k in lay.stiffness(p)),
        D,
    )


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
    Q, dQ = v.at_gauss("q", v.degree + 2)
    w = v.grid.gauss(v.degree + 2)[1]
    u3 = (
        2.0
        * (Q[:, 0] * dQ[:, 3] - Q[:, 3] * dQ[:, 0] + Q[:, 2] * dQ[:, 1] - Q[:, 1] * dQ[:, 2])
        / np.sum(Q * Q, axis=1)
    )
    return float(w @ u3) / (2.0 * np.pi)


def fuller(v: RodView):
    """Fuller's writhe w.r.t. ``e_z`` with its validity diagnostic (``FullerWrithe``).

    As :func:`rodcont.rod.writhe.fuller_writhe` on :meth:`RodView.centreline` (its default
    ``max(8, p + 3)`` Gauss points per piece; the tangent at the breaks is the nodal one).
    """
    nq = max(8, v.degree + 3)
    x, w, _ = v.grid.gauss(nq)
    t, dt = v.at_gauss("t", nq)
    return fuller_writhe_sampled(
        x, w, t, dt, v.grid.breaks, v.t[:: v.degree], threshold=FULLER_THRESHOLD
    )


def gauss(v: RodView, max_points: int = 64) -> float:
    """Gauss double-integral writhe of the centreline closed along ``±e_z``.

    ``max(12, 2p + 4)`` Gauss points per piece, and pairs of pieces that come within ``d`` of
    each other (the kernel peaks like ``1/d²`` there) with ``5 h / d`` (``h`` the longest
    piece), at most ``max_points`` (:func:`~rodcont.rod.writhe.gauss_writhe`'s ``max_nq``).
    Measured on the buckled rod (pieces ``h = 1/60``): 12 points give 1e-10 while the strands
    stay ``d > 0.05`` apart, but 1e-3 at ``d = 2e-3``, where 48 points give 4e-9. Below
    ``d ≈ 1e-3`` the cap limits the accuracy (1e-7 … 1e-3). Refining only the close pairs
    costs a small fraction of the whole double sum at 64 points, with the same values
    (within 2e-10, and closer to a 200-point reference).
    """
    nq = max(12, 2 * v.degree + 4)
    return gauss_writhe(v.centreline(), closure="axis", nq=nq, max_nq=max(nq, max_points))


def energy(v: RodView) -> float:
    """Elastic energy ``½ ∫ m·K⁻¹m ds`` (Gauss rule of order 2(p+2) on every piece)."""
    w = v.grid.gauss(v.degree + 2)[1]
    m = body_moment(v.at_gauss("q", v.degree + 2)[0], v.at_gauss("M", v.degree + 2)[0])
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
    L, grid = v.length, v.grid
    sg, op = grid.mirror_samples(L, samples)
    R = v.apply("R", op, 0)[0]

    def partner(s: float) -> tuple[list, list, list]:
        a, b = v.scalar_at("R", s, 2), v.scalar_at("R", L - s, 2)
        sign = (1.0, -1.0, 1.0)  # d/ds of R(L − s) flips once per derivative
        w = [[x - sign[k] * y for x, y in zip(a[k], b[k], strict=True)] for k in range(3)]
        return w, a[1], b[1]  # the strands' tangents: R' at s and at L − s

    w = R[:samples] - R[samples:]
    return _signed_neck(sg, np.einsum("ij,ij->i", w, w), partner, L)


def mirror_distance_half(
    h: RodView, samples: int = 600, sampled: tuple[np.ndarray, np.ndarray] | None = None
) -> float:
    """:func:`mirror_distance` of a symmetric solution from its computed half ``h``
    (:func:`half_view`), without building the other half.

    The partner of ``s`` is its image under the π rotation ``R_a`` about the axis ``a``
    through ``C = (0, 0, Z/2)`` (:mod:`rodcont.rod.symmetry`), so ``R(s) − R(L − s) =
    (I − R_a)(R(s) − C) = 2 P (R(s) − C)`` with ``P = I − a aᵀ``, and ``t(L − s) = −R_a t(s)``:
    the same samples, minima and sign on half the data. ``sampled``: the arc lengths and
    ``|2 P (R − C)|²`` of samples already computed (the compiled kernel's), instead of
    ``samples`` uniform ones.
    """
    L, grid = h.length, h.grid
    a = symmetry_axis(h.turns)
    P2 = 2.0 * (np.eye(3) - np.outer(a, a))
    cz = float(h.R[-1, 2])  # C = (0, 0, R_z(L/2) = Z/2)
    if sampled is None:
        sg, op = grid.mirror_samples(L, samples, partners=False)
        w = (h.apply("R", op, 0)[0] - np.array([0.0, 0.0, cz])) @ P2.T
        sampled = sg, np.einsum("ij,ij->i", w, w)
    P2l, Ral = P2.tolist(), (2.0 * np.outer(a, a) - np.eye(3)).tolist()

    def partner(s: float) -> tuple[list, list, list]:
        E = h.scalar_at("R", s, 2)
        E[0][2] -= cz
        return [_matvec(P2l, e) for e in E], E[1], [-x for x in _matvec(Ral, E[1])]  # P = Pᵀ

    return _signed_neck(*sampled, partner, L)


def _matvec(A: list, x: list) -> list:
    return [
        A[0][0] * x[0] + A[0][1] * x[1] + A[0][2] * x[2],
        A[1][0] * x[0] + A[1][1] * x[1] + A[1][2] * x[2],
        A[2][0] * x[0] + A[2][1] * x[1] + A[2][2] * x[2],
    ]


def _dot(a: list, b: list) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _signed_neck(sg: np.ndarray, dd: np.ndarray, partner, L: float) -> float:
    """The core of :func:`mirror_distance`: squared partner distances ``dd`` sampled at the
    increasing ``sg``; ``partner(s)`` gives the difference ``w`` and its first two
    s-derivatives at one point ``s``, and the two strands' tangents ``R'`` there (3-lists).
    The few sampled minima are refined one by one in plain Python: on such small data
    numpy's cost per call would be most of the time.

    Newton on ``g = w·w'`` starts at the vertex of the parabola through the three samples
    (error O(h³)) and stops once its step is below 1e-7 L: the next one, by quadratic
    convergence, would be ~1e-14 L, and the distance, stationary there, is then exact to
    rounding. ``w`` at the last point comes from the Taylor polynomial of the last evaluation
    (error ~ step³ |w⁽³⁾|), the sign's tangents from that evaluation (≤ 1e-7 L away)."""
    i = np.flatnonzero((dd[1:-1] < dd[:-2]) & (dd[1:-1] <= dd[2:])) + 1
    if i.size == 0:
        return float("nan")
    lo, hi = sg[i - 1], sg[i + 1]
    a, b = lo - sg[i], hi - sg[i]  # a < 0 < b
    fa, fb = dd[i - 1] - dd[i], dd[i + 1] - dd[i]
    num, den = fa * b * b - fb * a * a, fa * b - fb * a
    shift = np.divide(0.5 * num, den, out=np.zeros(i.size), where=den > 0)
    starts = np.minimum(np.maximum(sg[i] + shift, lo), hi)
    best: tuple = (np.inf, None, None, None)
    for s, a, b in zip(starts.tolist(), lo.tolist(), hi.tolist(), strict=True):
        for _ in range(30):  # Newton on g = w.w', kept in the bracket
            (w0, w1, w2), t1, t2 = partner(s)
            g, dg = _dot(w0, w1), _dot(w1, w1) + _dot(w0, w2)
            s_new = min(max(s - (g / dg if dg > 0 else 0.0), a), b)
            step, s = s_new - s, s_new
            if abs(step) < 1e-7 * L:
                break
        else:  # not converged (e.g. bouncing between the bracket's ends): evaluate at s
            (w0, w1, w2), t1, t2 = partner(s)
            step = 0.0
        w = [x + step * (y + 0.5 * step * z) for x, y, z in zip(w0, w1, w2, strict=True)]
        d = _dot(w, w) ** 0.5
        if d < best[0]:
            best = (d, w, t1, t2)
    d, w, t1, t2 = best
    if w is None:  # no finite distance (NaN data)
        return float("nan")
    (a0, a1, a2), (b0, b1, b2) = t1, t2
    chi = _dot(w, [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    return float(d) * (1.0 if chi >= 0 else -1.0)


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

    # Per-point monitors of the half rod come from its computed half: every one is symmetric
    # under the π rotation (u3, Fuller's integrand, the energy density, H, |q|, M·t, 1 + t·e_z;
    # see docs/rod.md), so the integrals over the rod are twice the half's and the rest equal.
    # Only the Gauss writhe (at labels) needs the whole closed curve.
    half = lay.formulation == "half"
    k = 2.0 if half else 1.0
    if len(prob.segments) == 1:
        prob.on_discretise.append(lambda coll: kernel(coll, half=half))  # with the model

    def P(sol):
        return half_view(sol, lay) if half else view(sol, lay)

    def cached(sol, key, fn, whole=False, with_sol=True):
        c = sol.cache.setdefault("rod", {})
        if key not in c:
            v = V(sol) if whole else P(sol)
            c[key] = fn(v, sol) if with_sol else fn(v)
        return c[key]

    # twist, Fuller's writhe, energy and H from the compiled kernel where there is one (one
    # segment), else by numpy on the view: the same formulas (tests compare them)
    def scaled_fuller(v, sol):
        kr = compiled(sol, lay)
        if kr is None:
            f = fuller(v)
            return replace(f, writhe=k * f.writhe) if half else f
        i = int(np.argmin(kr.fuller_den))
        margin = float(kr.fuller_den[i])
        return FullerWrithe(k * kr.fuller, margin, float(kr.fuller_x[i]), margin > FULLER_THRESHOLD)

    def integral(name, fn):
        def value(v, sol):
            kr = compiled(sol, lay)
            return k * (fn(v) if kr is None else getattr(kr, name))

        return value

    def fw(sol):
        return cached(sol, "fuller", scaled_fuller)

    def tw(sol):
        return cached(sol, "twist", integral("twist", twist))

    def ext(sol):
        return k * extension(P(sol))

    def en(sol):
        return cached(sol, "energy", integral("energy", energy))

    prob.add_monitor("extension", ext)
    prob.add_monitor("torque", lambda sol: torque(P(sol)))
    prob.add_monitor("twist", tw)
    prob.add_monitor("writhe", lambda sol: fw(sol).writhe)
    prob.add_monitor("fuller_margin", lambda sol: fw(sol).min_one_plus_cos)
    prob.add_monitor("fuller_valid", lambda sol: float(fw(sol).valid))
    prob.add_monitor("link_defect", lambda sol: sol.params["turns"] - tw(sol) - fw(sol).writhe)
    prob.add_monitor("energy", en)

    def ham(sol):
        kr = compiled(sol, lay)
        return (
            kr.hamiltonian
            if kr is not None
            else cached(sol, "hamiltonian", hamiltonian, with_sol=False)
        )

    prob.add_monitor("hamiltonian", lambda sol: float(ham(sol)[0]))
    prob.add_monitor("hamiltonian_spread", lambda sol: float(np.ptp(ham(sol))))
    prob.add_monitor(
        "quat_norm_error", lambda sol: float(np.max(np.abs(np.linalg.norm(P(sol).q, axis=1) - 1)))
    )
    if isotropic:
        prob.add_monitor(
            "twist_moment_residual", lambda sol: twist_moment_residual(P(sol), tw(sol))
        )

    def neck(v, sol):
        if not half:
            return mirror_distance(v)
        kr = compiled(sol, lay)
        return mirror_distance_half(v, sampled=None if kr is None else (kr.mirror_s, kr.mirror_dd))

    def mirror(sol):
        return cached(sol, "mirror", neck)

    prob.add_monitor("mirror_distance", mirror)

    def wg(sol):
        return cached(sol, "gauss", gauss, whole=True, with_sol=False)

    prob.add_monitor("writhe_gauss", wg, at_labels_only=True)
    prob.add_monitor(
        "link_defect_gauss",
        lambda sol: sol.params["turns"] - tw(sol) - wg(sol),
        at_labels_only=True,
    )
    if scales is not None and not scales.trivial:
        suffix = (
            {"length": "_nm", "moment": "_pN_nm"}
            if scales.system == "physical"
            else {"length": "_user", "moment": "_user"}
        )
        prob.add_monitor("end_to_end" + suffix["length"], lambda sol: ext(sol) * scales.length)
        prob.add_monitor("torque" + suffix["moment"], lambda sol: torque(P(sol)) * scales.moment)
        prob.add_monitor("energy" + suffix["moment"], lambda sol: en(sol) * scales.moment)
        if scales.system == "physical" and scales.kT is not None:
            prob.add_monitor("energy_kT", lambda sol: en(sol) * scales.moment / scales.kT)
