"""Gauss–Legendre collocation of a :class:`~rodcont.bvp.BVP` on a mesh (+ mesh adaptation).

On each of the NTST intervals ``[σ_j, σ_j + h_j]`` of a segment (every segment has its own
NTST and mesh) the solution is the polynomial of
degree NCOL = m through the mesh value ``x_j`` (τ = 0) and the *stage values* ``X_jk`` at the
Gauss points ``τ = c_k``; it is collocated at the Gauss points and continuous across intervals.

Unknown vector ``u`` (per segment, then the free parameters)::

    [ x_0 … x_NTST | X_00 … X_0(m-1) X_10 … | … next segment … | p_free ]

Equations, in this order::

    collocation   (Σ_i D_ki P_ji) / h_j − ℓ f(s_jk, X_jk, p) = 0     n·m per interval
    continuity     x_{j+1} − Σ_i E_i P_ji = 0                         n   per interval
    conditions     g(a, b, p) = 0
    integrals      Σ_seg ℓ Σ_j h_j Σ_k b_k h(s_jk, X_jk, p) = 0

The residual of one interval is written once (SX) and ``map``-ped over the mesh; the sparse
Jacobian comes from CasADi's AD. The mesh enters as an input, so mesh adaptation never rebuilds.
At mesh points the error is O(h^{2m}) (superconvergence), inside intervals O(h^{m+1}).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from .bvp import BVP, EndValues, ProblemError

log = logging.getLogger(__name__)

NCOL_RANGE = (1, 7)


@dataclass(frozen=True)
class Basis:
    """Gauss–Legendre nodes and the Lagrange basis on τ = (0, c_1, …, c_m).

    Built with barycentric weights (never a Vandermonde inverse, which loses ~1e-11 at m = 7).
    """

    m: int
    c: np.ndarray  # Gauss nodes in (0, 1)
    b: np.ndarray  # Gauss weights on (0, 1)
    nodes: np.ndarray  # (0, c_1, …, c_m)
    w: np.ndarray  # barycentric weights 1 / Π_{j≠i} (τ_i − τ_j)
    D: np.ndarray  # D[k, i] = ℓ_i'(c_k)
    E: np.ndarray  # E[i] = ℓ_i(1)
    Dm: np.ndarray  # Dm[i] = ℓ_i^{(m)} (constant) = m! w_i
    err_const: float  # max_τ |Π(τ − c_k)| / (m + 1)!
    A: np.ndarray  # Butcher matrix: stage values X = x_0 + h A f for derivatives f at the c_k

    @staticmethod
    def gauss(m: int) -> Basis:
        x, wq = np.polynomial.legendre.leggauss(m)
        c, b = (x + 1) / 2, wq / 2
        nodes = np.concatenate([[0.0], c])
        diff = nodes[:, None] - nodes[None, :]
        np.fill_diagonal(diff, 1.0)
        w = 1.0 / np.prod(diff, axis=1)
        D = np.zeros((m, m + 1))
        for k in range(m):
            a = k + 1  # collocation point c_k is node a
            for i in range(m + 1):
                if i != a:
                    D[k, i] = (w[i] / w[a]) / (nodes[a] - nodes[i])
            D[k, a] = -np.sum(D[k])
        t = w / (1.0 - nodes)
        E = t / np.sum(t)
        Dm = w * math.factorial(m)
        tau = np.linspace(0, 1, 2001)
        err_const = np.max(np.abs(np.prod(tau[:, None] - c[None, :], axis=1)))
        err_const /= math.factorial(m + 1)
        A = np.linalg.inv(D[:, 1:])  # D X + D_0 x_0 = h f with D_0 = −D 1 (constants)
        return Basis(m, c, b, nodes, w, D, E, Dm, float(err_const), A)

    def gauss_values(self, tau: np.ndarray) -> np.ndarray:
        """Values ``L[a, k]`` at ``τ_a`` of the Lagrange basis on the Gauss nodes alone
        (degree m − 1: the interpolant of the algebraic unknowns)."""
        tau = np.asarray(tau, float)
        diff = self.c[:, None] - self.c[None, :]
        np.fill_diagonal(diff, 1.0)
        w = 1.0 / np.prod(diff, axis=1)
        d = tau[:, None] - self.c[None, :]
        exact = d == 0
        d[exact] = 1.0
        t = w / d
        L = t / t.sum(axis=1, keepdims=True)
        rows = exact.any(axis=1)
        L[rows] = exact[rows]
        return L

    def values(self, tau: np.ndarray) -> np.ndarray:
        """Basis values ``L[a, i] = ℓ_i(τ_a)`` (barycentric formula, exact at the nodes)."""
        tau = np.asarray(tau, float)
        d = tau[:, None] - self.nodes[None, :]
        exact = np.flatnonzero(d == 0)  # usually none off the nodes: skip the fix-up
        if exact.size:
            d.flat[exact] = 1.0
        t = self.w / d
        # the row sums as a product with ones: a third of the cost of t.sum(axis=1)
        L = t / (t @ np.ones(self.m + 1))[:, None]
        if exact.size:
            L[exact // (self.m + 1)] = 0.0
            L.flat[exact] = 1.0
        return L


@dataclass
class SegmentLayout:
    name: str
    n: int
    mesh_slice: slice
    stage_slice: slice
    ntst: int  # the segment's mesh intervals
    mesh_block: slice  # its σ-mesh within the mesh vector
    nz: int = 0  # algebraic unknowns (at the stage points only)
    stride: int = 0  # unknowns per stage point: n states, then nz algebraic (set from n, nz)

    def __post_init__(self) -> None:
        self.stride = self.n + self.nz


NtstSpec = int | Mapping[str, int] | Sequence[int] | None


def segment_ntsts(bvp: BVP, ntst: NtstSpec) -> tuple[int, ...]:
    """NTST of every segment of ``bvp`` from ``ntst``: an int (every segment), a mapping
    segment name -> int or a sequence in segment order; a segment the mapping leaves out (or
    every segment, for ``None``) takes its own default (``Segment.ntst``)."""
    names = [seg.name for seg in bvp.segments]
    key = "discretization.ntst"
    if ntst is None:
        given: dict = {}
    elif isinstance(ntst, Mapping):
        unknown = [k for k in ntst if k not in names]
        if unknown:
            raise ProblemError(f"{key}: unknown segment(s) {unknown}; segments {names}")
        given = dict(ntst)
    elif isinstance(ntst, int) and not isinstance(ntst, bool):
        given = dict.fromkeys(names, ntst)
    elif isinstance(ntst, Sequence) and not isinstance(ntst, str):
        if len(ntst) != len(names):
            raise ProblemError(f"{key}: {len(ntst)} values for {len(names)} segments {names}")
        given = dict(zip(names, ntst, strict=True))
    else:
        raise ProblemError(
            f"{key} must be an integer >= 1 or a mapping segment -> integer, got {ntst!r}"
        )
    out = []
    for seg in bvp.segments:
        v = given.get(seg.name, seg.ntst)
        if v is None:
            raise ProblemError(
                f"{key}: no NTST for segment {seg.name!r} (give an integer, "
                "a mapping with every segment, or the segment's own ntst)"
            )
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            where = key if isinstance(ntst, int) else f"{key}[{seg.name!r}]"
            raise ProblemError(f"{where} must be an integer >= 1, got {v!r}")
        out.append(int(v))
    return tuple(out)


@dataclass(frozen=True, eq=False)  # compared by identity (a cache key)
class _MeshData:
    """Quantities of one mesh shared by the numeric helpers, stacked over segments.

    Computed once per mesh (the mesh changes only when adapted) with the same expressions,
    hence the same rounding, as the per-call code they replace. Read-only.
    """

    sg: tuple[np.ndarray, ...]  # per segment: its mesh (NTST_i + 1)
    h: tuple[np.ndarray, ...]  # per segment: interval lengths (NTST_i)
    nodes: tuple[np.ndarray, ...]  # per segment: σ at mesh then stage nodes, in ``u`` order
    weights: np.ndarray  # (size,) norm weights of the states (free parameters zero)


class Collocation:
    """A BVP discretised on NTST × NCOL with a chosen set of free parameters.

    Parameters
    ----------
    bvp
        The problem.
    ntst
        Number of mesh intervals (AUTO's NTST) of every segment (an int), or per segment: a
        mapping segment name -> int (segments left out take their ``Segment.ntst``) or a
        sequence in segment order. ``self.ntsts`` is the tuple per segment; ``self.ntst`` the
        int when all are equal, else that tuple. The mesh vector is the concatenation of the
        segments' σ-meshes (``NTST_i + 1`` values each).
    ncol
        Number of Gauss points per interval (AUTO's NCOL), the same in every segment.
    free
        Names of the unknown parameters, the continuation parameter first.
    compiled
        Evaluate the residual and Jacobian by generated C (:mod:`rodcont.compiled`: needs a C
        compiler, once per model, discretisation and machine; faster than CasADi's virtual
        machine, see the README); falls back to the virtual machine with a warning.
        ``self.compiled`` says which is used.
    """

    def __init__(
        self, bvp: BVP, ntst: NtstSpec, ncol: int, free: list[str], compiled: bool = False
    ):
        bvp.check()
        self.ntsts = segment_ntsts(bvp, ntst)
        if not isinstance(ncol, int) or not NCOL_RANGE[0] <= ncol <= NCOL_RANGE[1]:
            raise ProblemError(
                f"discretization.ncol must be an integer in {NCOL_RANGE}, got {ncol!r}"
            )
        unknown = [f for f in free if f not in bvp.parameters]
        if unknown:
            raise ProblemError(f"unknown free parameter(s) {unknown}; known {list(bvp.parameters)}")
        if len(set(free)) != len(free):
            raise ProblemError(f"free parameters repeated: {free}")
        uniform = len(set(self.ntsts)) == 1
        self.ntst: int | tuple[int, ...] = self.ntsts[0] if uniform else self.ntsts
        self.bvp, self.ncol, self.free = bvp, ncol, list(free)
        self.basis = Basis.gauss(ncol)
        self.param_names = list(bvp.parameters)
        self.free_index = [self.param_names.index(f) for f in self.free]
        self.layout: list[SegmentLayout] = []
        off = moff = 0
        for seg, nt in zip(bvp.segments, self.ntsts, strict=True):
            nm, ns = seg.n * (nt + 1), (seg.n + seg.nz) * nt * ncol
            self.layout.append(
                SegmentLayout(
                    seg.name,
                    seg.n,
                    slice(off, off + nm),
                    slice(off + nm, off + nm + ns),
                    nt,
                    slice(moff, moff + nt + 1),
                    seg.nz,
                )
            )
            off += nm + ns
            moff += nt + 1
        self.n_states_total = off
        self.mesh_size = moff
        self.size = off + len(self.free)
        self._coeffs = [self._segment_coeffs(lay) for lay in self.layout]
        self._unit_grids = [np.linspace(0.0, 1.0, nt + 1) for nt in self.ntsts]
        ends = np.cumsum([0, *self.ntsts]).tolist()
        self._interval_blocks = [slice(a, b) for a, b in zip(ends[:-1], ends[1:], strict=True)]
        # small caches keyed on array contents (see _mesh_data, _error_terms)
        self._mesh_cache: dict[tuple, _MeshData] = {}
        self._node_positions: dict[tuple[int, int], np.ndarray] = {}
        self._error_cache: (
            tuple[tuple[bytes, bytes], tuple[float, tuple[np.ndarray, ...]]] | None
        ) = None
        t0 = time.perf_counter()
        self._build()
        if self.n_equations != self.size - 1:
            n_bc = self.n_equations - self.n_collocation
            need = self.size - 1 - self.n_collocation
            raise ProblemError(
                f"problem {bvp.name!r} with free parameters {self.free}: {n_bc} boundary/"
                f"integral conditions but {need} are needed (states "
                f"{sum(s.n for s in bvp.segments)}"
                f" + free parameters besides the continuation parameter {len(self.free) - 1})"
            )
        self.evaluation = self.residual_jacobian  # what the Evaluator calls
        self.compiled = compiled and self._compile()
        for hook in bvp.on_discretise:
            hook(self)
        self.build_time = time.perf_counter() - t0
        log.debug("built %s: %d unknowns in %.3f s", bvp.name, self.size, self.build_time)

    # ------------------------------------------------------------------------------------
    # symbolic construction
    def _param_expr(self, u_free: ca.MX, p_all: ca.MX) -> list:
        p = [p_all[i] for i in range(len(self.param_names))]
        for k, i in enumerate(self.free_index):
            p[i] = u_free[k]
        return p

    def _interval_function(self, seg, p_names) -> ca.Function:
        m, n, nz, B = self.ncol, seg.n, seg.nz, self.basis
        xj = ca.SX.sym("xj", n)
        X = ca.SX.sym("X", n + nz, m)  # stage values: the states, then the algebraic unknowns
        xj1 = ca.SX.sym("xj1", n)
        pv = ca.SX.sym("p", len(p_names))
        sig0, h = ca.SX.sym("sig0"), ca.SX.sym("h")
        pd = {nm: pv[i] for i, nm in enumerate(p_names)}
        ell = seg.length(pd) if callable(seg.length) else seg.length
        P = ca.horzcat(xj, X[:n, :]) if nz else ca.horzcat(xj, X)  # n × (m+1)
        names = seg.states + seg.algebraic
        res_col = []
        for k in range(m):
            xk = {nm: X[i, k] for i, nm in enumerate(names)}
            s = ell * (sig0 + B.c[k] * h)
            f = seg.rhs(s, xk, pd)
            if len(f) != n + nz:
                raise ProblemError(
                    f"segment {seg.name!r}: rhs returns {len(f)} components for {n} states"
                    + (f" and {nz} algebraic residuals" if nz else "")
                )
            dP = P @ B.D[k]
            if nz:  # the algebraic residuals beside the collocation rows of their point
                res_col.append(ca.vertcat(dP / h - ell * ca.vertcat(*f[:n]), *f[n:]))
            else:
                res_col.append(dP / h - ell * ca.vertcat(*f))
        res_cont = xj1 - P @ B.E
        integ = []
        for itg in self.bvp.integrals:
            if itg.segments is not None and seg.name not in itg.segments:
                integ.append(ca.SX(0))
                continue
            acc = 0
            for k in range(m):
                xk = {nm: X[i, k] for i, nm in enumerate(names)}
                acc += B.b[k] * itg.fn(ell * (sig0 + B.c[k] * h), xk, pd)
            integ.append(ell * h * acc)
        outs = [ca.vertcat(*res_col), res_cont, ca.vertcat(*integ) if integ else ca.SX(0, 1)]
        return ca.Function(f"interval_{seg.name}", [xj, X, xj1, pv, sig0, h], outs)

    def _interval_args(
        self, u: ca.MX, mesh: ca.MX, pvec: ca.MX, si: int
    ) -> tuple[list, dict, dict]:
        """Arguments of segment ``si``'s interval function mapped over the mesh
        (``x_j``, ``X_j``, ``x_{j+1}``, parameters, ``σ_j``, ``h_j``), and its start and end
        values by state: the layout of ``u`` for both residual builders (here and
        :func:`rodcont.compiled.residual_jacobian`)."""
        m, seg, lay = self.ncol, self.bvp.segments[si], self.layout[si]
        N = lay.ntst
        xm = ca.reshape(u[lay.mesh_slice], seg.n, N + 1)
        Xs = ca.reshape(u[lay.stage_slice], lay.stride, N * m)
        sg = mesh[lay.mesh_block]
        args = [xm[:, :N], Xs, xm[:, 1:], pvec, sg[:N].T, (sg[1:] - sg[:-1]).T]
        return (
            args,
            {nm: xm[i, 0] for i, nm in enumerate(seg.states)},
            {nm: xm[i, N] for i, nm in enumerate(seg.states)},
        )

    def _conditions(self, starts: dict, ends: dict, params: list) -> list:
        """The boundary conditions' expressions, from the segments' start and end values
        (``{segment: {state: expr}}``) and the parameter expressions (shared with
        :func:`rodcont.compiled.residual_jacobian`, which must give the same rows)."""
        a, b = EndValues(starts), EndValues(ends)
        pd = dict(zip(self.param_names, params, strict=True))
        conds = []
        for c in self.bvp.conditions:
            g = c.fn(a, b, pd)
            conds.extend([g] if not isinstance(g, list | tuple) else list(g))
        return conds

    def _build(self) -> None:
        bvp = self.bvp
        u = ca.MX.sym("u", self.size)
        p_all = ca.MX.sym("p", len(self.param_names))
        mesh = ca.MX.sym("mesh", self.mesh_size)
        pl = self._param_expr(u[self.n_states_total :], p_all)
        pvec = ca.vertcat(*pl)
        col, cont, integ_total = [], [], 0
        starts, ends = {}, {}
        for si, seg in enumerate(bvp.segments):
            args, starts[seg.name], ends[seg.name] = self._interval_args(u, mesh, pvec, si)
            rc, rk, ri = self._interval_function(seg, self.param_names).map(self.ntsts[si])(*args)
            col.append(ca.vec(rc))
            cont.append(ca.vec(rk))
            if bvp.integrals:
                integ_total = integ_total + ca.sum2(ri)
        conds = self._conditions(starts, ends, pl)
        local = ca.vertcat(*col, *cont, *conds)
        integ = ca.vertcat(*([integ_total] if bvp.integrals else []))
        res = ca.vertcat(local, integ)
        self.n_collocation = sum(c.numel() for c in col) + sum(c.numel() for c in cont)
        self.n_equations = res.numel()
        # the integral rows are dense (every stage value): their own Jacobian (reverse mode, one
        # sweep per row) keeps them out of the column colouring of the banded rest, which they
        # would make one forward sweep per unknown (a build several times slower)
        J = ca.vertcat(ca.jacobian(local, u), ca.jacobian(integ, u))
        self.residual_jacobian = ca.Function("FJ", [u, p_all, mesh], [res, J]).expand()
        sp = self.residual_jacobian.sparsity_out(1)
        self.jac_sparsity = (np.array(sp.row()), np.array(sp.colind()), sp.shape)
        self._sym = (u, p_all, mesh, res)
        self._error_eval = _BufferedFunction(self._error_function())

    def _compile(self) -> bool:
        """Replace :attr:`evaluation` by its compiled equivalent, checked against it at a
        reproducible random point and near the problem's own parameters (True if done)."""
        from . import compiled

        rng = np.random.default_rng(7)
        u0, p0 = rng.standard_normal(self.size), rng.standard_normal(len(self.param_names))
        random_mesh = np.concatenate(
            [np.sort(np.concatenate([[0.0, 1.0], rng.random(nt - 1)])) for nt in self.ntsts]
        )
        probes = [
            [u0, p0, random_mesh],
            [
                0.1 * rng.standard_normal(self.size),
                self.param_vector(self.bvp.parameters),
                self.uniform_mesh(),
            ],
        ]
        try:
            fn = compiled.compile_function(compiled.residual_jacobian(self))
            for probe in probes:
                compiled.check_equal(self.residual_jacobian, fn, probe)
        except Exception as e:  # speed only: the virtual machine gives the same numbers
            log.warning("compiled evaluation unavailable (%s); using CasADi's virtual machine", e)
            return False
        self.evaluation = fn
        return True

    @cached_property
    def residual(self) -> ca.Function:
        """``(u, p, mesh) -> F`` alone (the IPOPT corrector's constraints; built when first
        needed: the Newton corrector evaluates it with the Jacobian)."""
        u, p_all, mesh, res = self._sym
        return ca.Function("F", [u, p_all, mesh], [res]).expand()

    def second_derivative(self) -> ca.Function:
        """``(u, p, mesh, v, w) -> F''(u)[v, w]`` (for branch-switching directions)."""
        if not hasattr(self, "_d2"):
            u, p_all, mesh, res = self._sym
            v, w = ca.MX.sym("v", self.size), ca.MX.sym("w", self.size)
            jv = ca.jtimes(res, u, v)
            d2 = ca.jtimes(jv, u, w)
            self._d2 = ca.Function("F2", [u, p_all, mesh, v, w], [d2]).expand()
        return self._d2

    # ------------------------------------------------------------------------------------
    # numeric helpers
    def chain_blocks(self) -> np.ndarray:
        """Block of every unknown along the mesh chain (for banded factorisations): mesh value
        j and the stage values of interval j form block j, segments follow one another; the
        free parameters are global (−1). Collocation rows then touch one block, continuity
        rows two neighbours."""
        out = np.full(self.size, -1)
        for lay in self.layout:
            nt, base = lay.ntst, lay.mesh_block.start
            out[lay.mesh_slice] = base + np.repeat(np.arange(nt + 1), lay.n)
            out[lay.stage_slice] = base + np.repeat(np.arange(nt), self.ncol * lay.stride)
        return out

    def uniform_mesh(self) -> np.ndarray:
        """Uniform σ-mesh of every segment, concatenated."""
        return np.concatenate(self._unit_grids)

    def segment_mesh(self, mesh: np.ndarray, si: int) -> np.ndarray:
        """The σ-mesh of segment ``si`` (a view into the mesh vector)."""
        return mesh[self.layout[si].mesh_block]

    def stage_sigma(self, sg: np.ndarray) -> np.ndarray:
        """σ at the stage nodes, shape (NTST, m)."""
        h = sg[1:] - sg[:-1]  # np.diff, without its Python overhead
        return sg[:-1, None] + h[:, None] * self.basis.c[None, :]

    def param_vector(self, params: dict[str, float]) -> np.ndarray:
        return np.array([float(params[n]) for n in self.param_names])

    def free_values(self, u: np.ndarray) -> dict[str, float]:
        return {n: float(u[self.n_states_total + k]) for k, n in enumerate(self.free)}

    def all_params(self, u: np.ndarray, p_fixed: np.ndarray) -> dict[str, float]:
        # tolist: the Python floats of float(x), in one call
        d = dict(zip(self.param_names, np.asarray(p_fixed, dtype=float).tolist(), strict=True))
        d.update(self.free_values(u))
        return d

    def unpack(self, u: np.ndarray, si: int) -> tuple[np.ndarray, np.ndarray]:
        """Mesh values (NTST_i+1, n) and stage values (NTST_i, m, n) of the states of segment
        ``si`` (views; the algebraic unknowns: :meth:`algebraic_values`)."""
        lay = self.layout[si]
        xm = u[lay.mesh_slice].reshape(lay.ntst + 1, lay.n)
        Xs = u[lay.stage_slice].reshape(lay.ntst, self.ncol, lay.stride)
        return xm, (Xs[:, :, : lay.n] if lay.nz else Xs)

    def algebraic_values(self, u: np.ndarray, si: int) -> np.ndarray:
        """Values (NTST_i, m, nz) of the algebraic unknowns of segment ``si`` at its Gauss
        points (a view)."""
        lay = self.layout[si]
        return u[lay.stage_slice].reshape(lay.ntst, self.ncol, lay.stride)[:, :, lay.n :]

    def evaluate_algebraic(self, u: np.ndarray, mesh: np.ndarray, si: int, sigma) -> np.ndarray:
        """Algebraic unknowns of segment ``si`` at arbitrary ``sigma`` (array (len, nz)): on
        each interval the polynomial of degree m − 1 through the Gauss-point values."""
        sigma = np.atleast_1d(np.asarray(sigma, float))
        sg = self.segment_mesh(mesh, si)
        j = self._interval_of(sg, sigma)
        L = self.basis.gauss_values((sigma - sg[j]) / (sg[j + 1] - sg[j]))  # (len, m)
        return np.einsum("ak,akn->an", L, self.algebraic_values(u, si)[j])

    def pack(self, parts: list[tuple[np.ndarray, np.ndarray]], free: ArrayLike) -> np.ndarray:
        """The unknown vector from ``(mesh values (NTST+1, n), stage values (NTST, m, n + nz))``
        per segment and the free parameters."""
        chunks = []
        for xm, Xs in parts:
            chunks += [np.asarray(xm).ravel(), np.asarray(Xs).ravel()]
        return np.concatenate(chunks + [np.asarray(free, float)])

    def from_function(self, mesh: np.ndarray, fn_per_segment, free: ArrayLike) -> np.ndarray:
        """Sample ``fn_per_segment[si](sigma) -> (len, n)`` at the mesh and stage nodes."""
        parts = []
        for si, lay in enumerate(self.layout):
            sg = self.segment_mesh(mesh, si)
            if lay.nz == 0:
                xm = np.asarray(fn_per_segment[si](sg), float).reshape(lay.ntst + 1, lay.n)
                st = self.stage_sigma(sg).ravel()
                Xs = np.asarray(fn_per_segment[si](st), float).reshape(lay.ntst, self.ncol, lay.n)
                parts.append((xm, Xs))
                continue
            # with algebraic unknowns: their columns (after the states') optional, else 0
            xm = np.asarray(fn_per_segment[si](sg), float).reshape(lay.ntst + 1, -1)[:, : lay.n]
            vs = np.asarray(fn_per_segment[si](self.stage_sigma(sg).ravel()), float)
            vs = vs.reshape(lay.ntst * self.ncol, -1)
            Xs = np.zeros((lay.ntst * self.ncol, lay.stride))
            Xs[:, : vs.shape[1]] = vs[:, : lay.stride]
            parts.append((xm, Xs.reshape(lay.ntst, self.ncol, lay.stride)))
        return self.pack(parts, free)

    def evaluate(self, u: np.ndarray, mesh: np.ndarray, si: int, sigma) -> np.ndarray:
        """States of segment ``si`` at arbitrary ``sigma`` (array (len, n))."""
        sigma = np.atleast_1d(np.asarray(sigma, float))
        sg = self.segment_mesh(mesh, si)
        j = self._interval_of(sg, sigma)
        tau = (sigma - sg[j]) / (sg[j + 1] - sg[j])
        L = self.basis.values(tau)  # (len, m+1)
        return np.einsum("ai,ain->an", L, u[self._coeffs[si][j]])

    def unknown_sigma(self, mesh: np.ndarray) -> np.ndarray:
        """σ of every state and algebraic unknown (length ``n_states_total``, ``u`` order):
        the node each value sits at, within its segment."""
        md = self._mesh_data(mesh)
        out = np.empty(self.n_states_total)
        for si, lay in enumerate(self.layout):
            nm = lay.ntst + 1
            out[lay.mesh_slice] = np.repeat(md.nodes[si][:nm], lay.n)
            out[lay.stage_slice] = np.repeat(md.nodes[si][nm:], lay.stride)
        return out

    def node_positions(self, si: int, k: int) -> np.ndarray:
        """Positions in ``u`` of state ``k`` of segment ``si`` at all mesh and stage nodes,
        in σ order (cached)."""
        key = (si, k)
        if key not in self._node_positions:
            lay = self.layout[si]
            self._node_positions[key] = np.append(
                self._coeffs[si][:, :, k].ravel(), lay.mesh_slice.start + lay.ntst * lay.n + k
            )
        return self._node_positions[key]

    def norm_weights(self, mesh: np.ndarray, theta: float | np.ndarray) -> np.ndarray:
        """Diagonal of the AUTO-like inner product: ∫ x·y dσ by Gauss quadrature + θ_p p q."""
        w = self._mesh_data(mesh).weights.copy()
        w[self.n_states_total :] = theta
        return w

    def error_estimate(self, u: np.ndarray, mesh: np.ndarray) -> float:
        """Estimated max-norm error of the piecewise polynomial inside intervals.

        ``C_m max_j h_j^{m+1} |x^{(m+1)}|``, with the (m+1)-st derivative from jumps of the
        m-th derivative (as in AUTO); in arc length units of σ (scale by the segment length
        for physical units). Mesh values are more accurate (O(h^{2m})).
        """
        return self._error_terms(u, mesh)[0]

    def adapted_mesh(self, u: np.ndarray, mesh: np.ndarray) -> np.ndarray:
        """Mesh equidistributing ∫ ‖x^{(m+1)}‖^{1/(m+1)} dσ (AUTO's criterion; the Euclidean
        norm over the states), per segment."""
        md = self._mesh_data(mesh)
        new = np.empty_like(mesh)
        for si, phi in enumerate(self._error_terms(u, mesh)[1]):
            sg, h = md.sg[si], md.h[si]
            nt, block = self.layout[si].ntst, self.layout[si].mesh_block
            mean = float((phi * h).sum())
            if not math.isfinite(mean) or mean <= 0:
                new[block] = sg
                continue
            phi = np.maximum(phi, 0.1 * mean)  # keep a floor: no interval grows without limit
            cum = np.empty(nt + 1)
            cum[0] = 0.0
            np.cumsum(phi * h, out=cum[1:])
            ns = np.interp(cum[-1] * self._unit_grids[si], cum, sg)  # cached unit grid
            ns[0], ns[-1] = 0.0, 1.0
            new[block] = ns
        return new

    def remesh(
        self, vectors: list[np.ndarray], mesh: np.ndarray, new_mesh: np.ndarray
    ) -> list[np.ndarray]:
        """Interpolate unknown vectors (a point, its tangent) from ``mesh`` onto ``new_mesh``."""
        old, new = self._mesh_data(mesh), self._mesh_data(new_mesh)
        out = np.empty((len(vectors), self.size))
        for si, lay in enumerate(self.layout):
            if lay.nz:
                for k, v in enumerate(vectors):
                    out[k, lay.mesh_slice.start : lay.stage_slice.stop] = self._segment_block(
                        lambda s, v=v, si=si: self.evaluate(v, mesh, si, s),
                        lambda s, v=v, si=si: self.evaluate_algebraic(v, mesh, si, s),
                        lay,
                        new.nodes[si],
                    )
                continue
            sig, sg = new.nodes[si], old.sg[si]
            j = self._interval_of(sg, sig)
            L = self.basis.values((sig - sg[j]) / old.h[si][j])  # shared by all vectors
            idx = self._coeffs[si][j]
            block = slice(lay.mesh_slice.start, lay.stage_slice.stop)  # u order = sig order
            for k, v in enumerate(vectors):
                # one einsum per vector, each on its own (C-ordered) gather: a strided batch
                # V[:, idx] makes einsum sum in another order (last bits differ for n = 1)
                out[k, block] = np.einsum("ai,ain->an", L, v[idx]).ravel()
        for k, v in enumerate(vectors):
            out[k, self.n_states_total :] = v[self.n_states_total :]
        return list(out)

    def _segment_block(
        self, states, algebraic, lay: SegmentLayout, nodes: np.ndarray
    ) -> np.ndarray:
        """Segment ``lay``'s part of ``u`` from ``states(σ) -> (len, n)`` at its mesh and stage
        nodes ``nodes`` (σ of the mesh nodes, then of the stage nodes) and, when it has
        algebraic unknowns, ``algebraic(σ) -> (len, nz)`` at the stage nodes."""
        nm = lay.ntst + 1
        x = states(nodes)
        if not lay.nz:
            return x.ravel()
        stage = np.empty((len(nodes) - nm, lay.stride))
        stage[:, : lay.n] = x[nm:]
        stage[:, lay.n :] = algebraic(nodes[nm:])
        return np.concatenate([x[:nm].ravel(), stage.ravel()])

    # ------------------------------------------------------------------------------------
    # precomputed indices and per-mesh caches of the numeric helpers
    def _segment_coeffs(self, lay: SegmentLayout) -> np.ndarray:
        """``(NTST, m + 1, n)`` positions in ``u`` of the interval coefficients of a segment."""
        nt, m = lay.ntst, self.ncol
        xm = np.arange(lay.mesh_slice.start, lay.mesh_slice.stop).reshape(nt + 1, lay.n)
        Xs = np.arange(lay.stage_slice.start, lay.stage_slice.stop).reshape(nt, m, lay.stride)
        Xs = Xs[:, :, : lay.n]
        return np.concatenate([xm[:-1, None, :], Xs], axis=1)

    @staticmethod
    def _interval_of(sg: np.ndarray, sigma: np.ndarray) -> np.ndarray:
        """Index of the interval of the (sorted) mesh ``sg`` holding each σ, the end intervals
        extended: ``clip(searchsorted(sg, σ, "right") − 1, 0, NTST − 1)`` in one call."""
        return np.searchsorted(sg[1:-1], sigma, side="right")

    def _mesh_data(self, mesh: np.ndarray) -> _MeshData:
        """The cached :class:`_MeshData` of ``mesh`` (keyed on its exact contents).

        Two entries: the helpers alternate between the current mesh and its adapted
        successor (adapted_mesh, remesh, then norm_weights on the new one).
        """
        mesh = np.asarray(mesh)
        key = (mesh.dtype.str, mesh.shape, mesh.tobytes())
        md = self._mesh_cache.get(key)
        if md is None:
            if len(self._mesh_cache) >= 2:
                del self._mesh_cache[next(iter(self._mesh_cache))]
            md = self._mesh_cache[key] = self._new_mesh_data(mesh)
        return md

    def _new_mesh_data(self, mesh: np.ndarray) -> _MeshData:
        m, B = self.ncol, self.basis
        weights = np.zeros(self.size)
        sgs, hs, nodes = [], [], []
        for lay in self.layout:
            sg = np.array(mesh[lay.mesh_block])
            h = sg[1:] - sg[:-1]
            hc = h[:, None]
            stage = sg[:-1, None] + hc * B.c
            # h_j b_k for every state
            weights[lay.stage_slice].reshape(lay.ntst, m, lay.stride)[...] = (hc * B.b)[:, :, None]
            sgs.append(sg)
            hs.append(h)
            nodes.append(np.concatenate([sg, stage.ravel()]))
        for a in (*sgs, *hs, *nodes, weights):
            a.flags.writeable = False
        return _MeshData(sg=tuple(sgs), h=tuple(hs), nodes=tuple(nodes), weights=weights)

    def _error_terms(self, u: np.ndarray, mesh: np.ndarray) -> tuple[float, tuple[np.ndarray, ...]]:
        """Error estimate and the mesh density ``‖x^{(m+1)}‖₂^{1/(m+1)}`` (Euclidean norm over
        the states) per interval, one array (NTST_i,) per segment, in one compiled call
        (:meth:`_error_function`).
        One cached entry: the continuation estimates the error of a point, then may adapt the
        mesh to it."""
        u = np.asarray(u, float)
        key = (u[: self.n_states_total].tobytes(), np.asarray(mesh, float).tobytes())
        if self._error_cache is None or self._error_cache[0] != key:
            err, phi = self._error_eval(u, mesh)
            phi = phi.copy()  # the buffer is reused
            phi.flags.writeable = False
            per = tuple(phi[b] for b in self._interval_blocks)  # views, read-only
            self._error_cache = (key, (float(err[0]), per))
        return self._error_cache[1]

    def _error_function(self) -> ca.Function:
        """``(u, mesh) -> (error, density)``: the m-th derivative of every interval from its
        coefficients, its jumps averaged to the intervals (mean of the neighbouring
        ``2 |Δ x^{(m)}| / (h_j + h_{j+1})``, AUTO's estimate of ``|x^{(m+1)}|``) for every
        segment, the largest ``C_m h_j^{m+1} |x^{(m+1)}|`` and the per-interval density of
        :meth:`adapted_mesh`. As SX arithmetic it costs one call instead of a dozen numpy ones
        per point. ``fmax`` skips NaN in the error; a NaN in the density leaves the mesh as it
        is (:meth:`adapted_mesh`)."""
        m, B = self.ncol, self.basis
        u = ca.SX.sym("u", self.size)
        mesh = ca.SX.sym("mesh", self.mesh_size)
        errs, dens = [], []
        for si, lay in enumerate(self.layout):
            nt = lay.ntst
            sg = mesh[lay.mesh_block].T  # row
            h = sg[1:] - sg[:-1]
            co = self._coeffs[si]  # (NTST, m+1, n)
            # m-th derivative, (n, NTST): column j from the coefficients of interval j
            dm = sum(
                B.Dm[i] * ca.reshape(u[co[:, i, :].ravel().tolist()], lay.n, nt)
                for i in range(m + 1)
            ) / ca.repmat(h**m, lay.n, 1)
            if nt == 1:
                jumps = ca.SX.zeros(lay.n, 1)
            else:
                dd = 2 * ca.fabs(dm[:, 1:] - dm[:, :-1]) / ca.repmat(h[:-1] + h[1:], lay.n, 1)
                jumps = ca.horzcat(dd[:, 0], 0.5 * (dd[:, :-1] + dd[:, 1:]), dd[:, -1])
            top = jumps[0, :]
            for k in range(1, lay.n):
                top = ca.fmax(top, jumps[k, :])
            errs.append(ca.mmax(B.err_const * h ** (m + 1) * top))
            # the density from the Euclidean norm of the state's derivative: invariant under
            # rotations of the states (a uniformly twisted rod's quaternion has a uniform
            # density, where the largest component's would vary with the phase)
            dens.append(ca.sqrt(ca.sum1(jumps * jumps)).T ** (1.0 / (m + 1)))
        err = errs[0]
        for e in errs[1:]:
            err = ca.fmax(err, e)
        return ca.Function("error_terms", [u, mesh], [err, ca.vertcat(*dens)])


SourceSpec = str | tuple[str, float, float]


def transfer(
    u: np.ndarray,
    old_coll: Collocation,
    old_mesh: np.ndarray,
    new_coll: Collocation,
    new_mesh: np.ndarray,
    sources: Mapping[str, SourceSpec] | None = None,
    params: Mapping[str, float] | None = None,
) -> np.ndarray:
    """Carry the unknown vector ``u`` of ``old_coll`` on ``old_mesh`` over to another
    discretisation (other NTSTs, meshes, segments, states or free parameters).

    Every segment of ``new_coll`` takes its states, at its mesh and stage nodes, from the
    piecewise polynomial of a segment of ``old_coll``: by default the segment of the same
    name over the whole σ-range; ``sources[new_name]`` may name another segment, or
    ``(old_name, σ_a, σ_b)`` a part of one (e.g. a segment split at a contact point: its
    pieces take ``(name, 0, σ_c)`` and ``(name, σ_c, 1)``; σ in the old segment's own [0, 1]).
    States (and algebraic unknowns, from the old polynomials through their Gauss-point values)
    are matched by name; a state (or a whole segment) without a source starts at 0 —
    a new unknown such as a contact force. Free parameters are matched by name: a free
    parameter of ``new_coll`` that was not free in ``old_coll`` takes ``params[name]``, else
    its value in ``new_coll.bvp.parameters``.

    Values are the old polynomial's (at σ = 1 the end's mesh value), so a solution on the
    same segments and mesh is reproduced to rounding, and a piecewise polynomial of degree
    ≤ NCOL is transferred exactly onto any mesh. The result is an initial guess: re-converge
    it on ``new_coll``.

    Returns
    -------
    numpy.ndarray
        The unknown vector of ``new_coll`` (length ``new_coll.size``).
    """
    sources = dict(sources or {})
    old_names = [seg.name for seg in old_coll.bvp.segments]
    unknown = {
        k: v for k, v in sources.items() if (v if isinstance(v, str) else v[0]) not in old_names
    }
    if unknown:
        raise ProblemError(f"transfer: source segment(s) {unknown} not in {old_names}")
    out = np.zeros(new_coll.size)
    new_md = new_coll._mesh_data(np.asarray(new_mesh, float))
    for si, seg in enumerate(new_coll.bvp.segments):
        spec = sources.get(seg.name, seg.name if seg.name in old_names else None)
        if spec is None:
            continue
        if isinstance(spec, str):
            name, a, b = spec, 0.0, 1.0
        else:
            name = spec[0]
            a, b = map(float, spec[1:])
        oi = old_names.index(name)
        oseg = old_coll.bvp.segments[oi]

        def states(nodes, a=a, b=b, oi=oi, oseg=oseg, seg=seg):
            sigma = np.clip(a + (b - a) * nodes, 0.0, 1.0)
            vals = old_coll.evaluate(u, old_mesh, oi, sigma)
            vals[sigma == 1.0] = old_coll.unpack(u, oi)[0][-1]  # the end's own mesh value
            return _by_name(vals, oseg.states, seg.states)

        def algebraic(nodes, a=a, b=b, oi=oi, oseg=oseg, seg=seg):
            if not oseg.nz:
                return np.zeros((len(nodes), seg.nz))
            sigma = np.clip(a + (b - a) * nodes, 0.0, 1.0)
            vals = old_coll.evaluate_algebraic(u, old_mesh, oi, sigma)
            return _by_name(vals, oseg.algebraic, seg.algebraic)

        lay = new_coll.layout[si]
        out[lay.mesh_slice.start : lay.stage_slice.stop] = new_coll._segment_block(
            states, algebraic, lay, new_md.nodes[si]
        )
    old_free = old_coll.free_values(u)
    defaults = new_coll.bvp.parameters if params is None else {**new_coll.bvp.parameters, **params}
    for k, name in enumerate(new_coll.free):
        out[new_coll.n_states_total + k] = old_free.get(name, defaults[name])
    return out


def _by_name(vals: np.ndarray, have: list[str], want: list[str]) -> np.ndarray:
    """Columns ``want`` of ``vals`` (columns named ``have``); zero where absent."""
    out = np.zeros((len(vals), len(want)))
    for k, name in enumerate(want):
        if name in have:
            out[:, k] = vals[:, have.index(name)]
    return out


class _BufferedFunction:
    """Zero-copy calls of a CasADi function of dense inputs (CasADi buffer API): ``inputs``
    and ``outputs`` are numpy arrays bound to its buffers; outputs are overwritten by the next
    call."""

    def __init__(self, fn: ca.Function):
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._buf, self.evaluate = fn.buffer()
        # CasADi's stubs require a `size` its Python binding takes from the memoryview, and
        # numpy's stubs declare ndarray a buffer only for Python >= 3.12
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for i, a in enumerate(self.outputs):
            self._buf.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, a in zip(self.inputs, args, strict=True):
            dst[:] = a
        self.evaluate()
        return self.outputs


class Evaluator:
    """Zero-copy evaluation of residual and Jacobian nonzeros (CasADi buffer API).

    The returned arrays are overwritten by the next call: copy what you keep.
    """

    def __init__(self, coll: Collocation, p_fixed: np.ndarray, mesh: np.ndarray):
        self._fn = _BufferedFunction(coll.evaluation)
        self._u, self._p, self._mesh = self._fn.inputs
        self._p[:], self._mesh[:] = p_fixed, mesh
        self.F, self.Jnz = self._fn.outputs
        self._eval = self._fn.evaluate

    def set_mesh(self, mesh: np.ndarray) -> None:
        self._mesh[:] = mesh

    @property
    def mesh(self) -> np.ndarray:
        return self._mesh

    @property
    def p_fixed(self) -> np.ndarray:
        return self._p

    def __call__(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._u[:] = u
        self._eval()
        return self.F, self.Jnz
