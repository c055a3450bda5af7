"""Gauss–Legendre collocation of a :class:`~rodcont.bvp.BVP` on a mesh (+ mesh adaptation).

On each of the NTST intervals ``[σ_j, σ_j + h_j]`` of a segment the solution is the polynomial of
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
from dataclasses import dataclass

import casadi as ca
import numpy as np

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
        return Basis(m, c, b, nodes, w, D, E, Dm, float(err_const))

    def values(self, tau: np.ndarray) -> np.ndarray:
        """Basis values ``L[a, i] = ℓ_i(τ_a)`` (barycentric formula, exact at the nodes)."""
        tau = np.asarray(tau, float)
        d = tau[:, None] - self.nodes[None, :]
        exact = d == 0
        d[exact] = 1.0
        t = self.w[None, :] / d
        L = t / np.sum(t, axis=1, keepdims=True)
        rows = np.any(exact, axis=1)
        L[rows] = exact[rows].astype(float)
        return L


@dataclass
class SegmentLayout:
    name: str
    n: int
    mesh_slice: slice
    stage_slice: slice


class Collocation:
    """A BVP discretised on NTST × NCOL with a chosen set of free parameters.

    Parameters
    ----------
    bvp
        The problem.
    ntst, ncol
        Number of mesh intervals and of Gauss points per interval (AUTO's NTST, NCOL).
    free
        Names of the unknown parameters, the continuation parameter first.
    """

    def __init__(self, bvp: BVP, ntst: int, ncol: int, free: list[str]):
        bvp.check()
        if not isinstance(ntst, int) or ntst < 1:
            raise ProblemError(f"discretization.ntst must be an integer >= 1, got {ntst!r}")
        if not isinstance(ncol, int) or not NCOL_RANGE[0] <= ncol <= NCOL_RANGE[1]:
            raise ProblemError(
                f"discretization.ncol must be an integer in {NCOL_RANGE}, got {ncol!r}"
            )
        unknown = [f for f in free if f not in bvp.parameters]
        if unknown:
            raise ProblemError(f"unknown free parameter(s) {unknown}; known {list(bvp.parameters)}")
        if len(set(free)) != len(free):
            raise ProblemError(f"free parameters repeated: {free}")
        self.bvp, self.ntst, self.ncol, self.free = bvp, ntst, ncol, list(free)
        self.basis = Basis.gauss(ncol)
        self.param_names = list(bvp.parameters)
        self.free_index = [self.param_names.index(f) for f in self.free]
        self.layout: list[SegmentLayout] = []
        off = 0
        for seg in bvp.segments:
            nm, ns = seg.n * (ntst + 1), seg.n * ntst * ncol
            self.layout.append(
                SegmentLayout(seg.name, seg.n, slice(off, off + nm), slice(off + nm, off + nm + ns))
            )
            off += nm + ns
        self.n_states_total = off
        self.size = off + len(self.free)
        t0 = time.perf_counter()
        self._build()
        self.build_time = time.perf_counter() - t0
        if self.n_equations != self.size - 1:
            n_bc = self.n_equations - self.n_collocation
            need = self.size - 1 - self.n_collocation
            raise ProblemError(
                f"problem {bvp.name!r} with free parameters {self.free}: {n_bc} boundary/"
                f"integral conditions but {need} are needed (states "
                f"{sum(s.n for s in bvp.segments)}"
                f" + free parameters besides the continuation parameter {len(self.free) - 1})"
            )
        log.debug("built %s: %d unknowns in %.3f s", bvp.name, self.size, self.build_time)

    # ------------------------------------------------------------------------------------
    # symbolic construction
    def _param_expr(self, u_free: ca.MX, p_all: ca.MX) -> list:
        p = [p_all[i] for i in range(len(self.param_names))]
        for k, i in enumerate(self.free_index):
            p[i] = u_free[k]
        return p

    def _interval_function(self, seg, p_names) -> ca.Function:
        m, n, B = self.ncol, seg.n, self.basis
        xj = ca.SX.sym("xj", n)
        X = ca.SX.sym("X", n, m)
        xj1 = ca.SX.sym("xj1", n)
        pv = ca.SX.sym("p", len(p_names))
        sig0, h = ca.SX.sym("sig0"), ca.SX.sym("h")
        pd = {nm: pv[i] for i, nm in enumerate(p_names)}
        ell = seg.length(pd) if callable(seg.length) else seg.length
        P = ca.horzcat(xj, X)  # n × (m+1)
        res_col = []
        for k in range(m):
            xk = {nm: X[i, k] for i, nm in enumerate(seg.states)}
            s = ell * (sig0 + B.c[k] * h)
            f = seg.rhs(s, xk, pd)
            if len(f) != n:
                raise ProblemError(
                    f"segment {seg.name!r}: rhs returns {len(f)} components for {n} states"
                )
            dP = P @ B.D[k]
            res_col.append(dP / h - ell * ca.vertcat(*f))
        res_cont = xj1 - P @ B.E
        integ = []
        for itg in self.bvp.integrals:
            if itg.segments is not None and seg.name not in itg.segments:
                integ.append(ca.SX(0))
                continue
            acc = 0
            for k in range(m):
                xk = {nm: X[i, k] for i, nm in enumerate(seg.states)}
                acc += B.b[k] * itg.fn(ell * (sig0 + B.c[k] * h), xk, pd)
            integ.append(ell * h * acc)
        outs = [ca.vertcat(*res_col), res_cont, ca.vertcat(*integ) if integ else ca.SX(0, 1)]
        return ca.Function(f"interval_{seg.name}", [xj, X, xj1, pv, sig0, h], outs)

    def _build(self) -> None:
        bvp, N, m = self.bvp, self.ntst, self.ncol
        u = ca.MX.sym("u", self.size)
        p_all = ca.MX.sym("p", len(self.param_names))
        mesh = ca.MX.sym("mesh", len(bvp.segments) * (N + 1))
        pl = self._param_expr(u[self.n_states_total :], p_all)
        pvec = ca.vertcat(*pl)
        col, cont, integ_total = [], [], 0
        starts, ends = {}, {}
        for si, (seg, lay) in enumerate(zip(bvp.segments, self.layout, strict=True)):
            n = seg.n
            xm = ca.reshape(u[lay.mesh_slice], n, N + 1)
            Xs = ca.reshape(u[lay.stage_slice], n, N * m)
            sg = mesh[si * (N + 1) : (si + 1) * (N + 1)]
            h = (sg[1:] - sg[:-1]).T
            fmap = self._interval_function(seg, self.param_names).map(N)
            rc, rk, ri = fmap(xm[:, :N], Xs, xm[:, 1:], pvec, sg[:N].T, h)
            col.append(ca.vec(rc))
            cont.append(ca.vec(rk))
            if bvp.integrals:
                integ_total = integ_total + ca.sum2(ri)
            starts[seg.name] = {nm: xm[i, 0] for i, nm in enumerate(seg.states)}
            ends[seg.name] = {nm: xm[i, N] for i, nm in enumerate(seg.states)}
        a, b = EndValues(starts), EndValues(ends)
        pd = dict(zip(self.param_names, pl, strict=True))
        conds = []
        self.condition_rows: list[tuple[str, int]] = []
        for c in bvp.conditions:
            g = c.fn(a, b, pd)
            g = [g] if not isinstance(g, list | tuple) else list(g)
            conds.extend(g)
            self.condition_rows.append((c.name, len(g)))
        res = ca.vertcat(*col, *cont, *conds, *([integ_total] if bvp.integrals else []))
        self.n_collocation = sum(c.numel() for c in col) + sum(c.numel() for c in cont)
        self.n_equations = res.numel()
        J = ca.jacobian(res, u)
        self.residual = ca.Function("F", [u, p_all, mesh], [res]).expand()
        self.residual_jacobian = ca.Function("FJ", [u, p_all, mesh], [res, J]).expand()
        sp = self.residual_jacobian.sparsity_out(1)
        self.jac_sparsity = (np.array(sp.row()), np.array(sp.colind()), sp.shape)
        self._sym = (u, p_all, mesh, res)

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
    def uniform_mesh(self) -> np.ndarray:
        return np.tile(np.linspace(0.0, 1.0, self.ntst + 1), len(self.bvp.segments))

    def segment_mesh(self, mesh: np.ndarray, si: int) -> np.ndarray:
        return mesh[si * (self.ntst + 1) : (si + 1) * (self.ntst + 1)]

    def stage_sigma(self, sg: np.ndarray) -> np.ndarray:
        """σ at the stage nodes, shape (NTST, m)."""
        h = np.diff(sg)
        return sg[:-1, None] + h[:, None] * self.basis.c[None, :]

    def param_vector(self, params: dict[str, float]) -> np.ndarray:
        return np.array([float(params[n]) for n in self.param_names])

    def free_values(self, u: np.ndarray) -> dict[str, float]:
        return {n: float(u[self.n_states_total + k]) for k, n in enumerate(self.free)}

    def all_params(self, u: np.ndarray, p_fixed: np.ndarray) -> dict[str, float]:
        d = dict(zip(self.param_names, map(float, p_fixed), strict=True))
        d.update(self.free_values(u))
        return d

    def unpack(self, u: np.ndarray, si: int) -> tuple[np.ndarray, np.ndarray]:
        """Mesh values (NTST+1, n) and stage values (NTST, m, n) of segment ``si``."""
        lay = self.layout[si]
        xm = u[lay.mesh_slice].reshape(self.ntst + 1, lay.n)
        Xs = u[lay.stage_slice].reshape(self.ntst, self.ncol, lay.n)
        return xm, Xs

    def pack(self, parts: list[tuple[np.ndarray, np.ndarray]], free: np.ndarray) -> np.ndarray:
        chunks = []
        for xm, Xs in parts:
            chunks += [np.asarray(xm).ravel(), np.asarray(Xs).ravel()]
        return np.concatenate(chunks + [np.asarray(free, float)])

    def from_function(self, mesh: np.ndarray, fn_per_segment, free: np.ndarray) -> np.ndarray:
        """Sample ``fn_per_segment[si](sigma) -> (len, n)`` at the mesh and stage nodes."""
        parts = []
        for si, lay in enumerate(self.layout):
            sg = self.segment_mesh(mesh, si)
            xm = np.asarray(fn_per_segment[si](sg), float).reshape(self.ntst + 1, lay.n)
            st = self.stage_sigma(sg).ravel()
            Xs = np.asarray(fn_per_segment[si](st), float).reshape(self.ntst, self.ncol, lay.n)
            parts.append((xm, Xs))
        return self.pack(parts, free)

    def evaluate(self, u: np.ndarray, mesh: np.ndarray, si: int, sigma) -> np.ndarray:
        """States of segment ``si`` at arbitrary ``sigma`` (array (len, n))."""
        sigma = np.atleast_1d(np.asarray(sigma, float))
        sg = self.segment_mesh(mesh, si)
        xm, Xs = self.unpack(u, si)
        j = np.clip(np.searchsorted(sg, sigma, side="right") - 1, 0, self.ntst - 1)
        tau = (sigma - sg[j]) / (sg[j + 1] - sg[j])
        L = self.basis.values(tau)  # (len, m+1)
        P = np.concatenate([xm[:-1, None, :], Xs], axis=1)  # (NTST, m+1, n)
        return np.einsum("ai,ain->an", L, P[j])

    def norm_weights(self, mesh: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Diagonal of the AUTO-like inner product: ∫ x·y dσ by Gauss quadrature + θ_p p q."""
        w = np.zeros(self.size)
        for si, lay in enumerate(self.layout):
            h = np.diff(self.segment_mesh(mesh, si))
            ws = (h[:, None] * self.basis.b[None, :])[:, :, None] * np.ones(lay.n)
            w[lay.stage_slice] = ws.ravel()
        w[self.n_states_total :] = theta
        return w

    def derivative_m(self, u: np.ndarray, mesh: np.ndarray, si: int) -> np.ndarray:
        """The (constant) m-th σ-derivative of the polynomial on each interval, (NTST, n)."""
        xm, Xs = self.unpack(u, si)
        P = np.concatenate([xm[:-1, None, :], Xs], axis=1)
        h = np.diff(self.segment_mesh(mesh, si))
        return np.einsum("i,jin->jn", self.basis.Dm, P) / h[:, None] ** self.ncol

    def _higher_derivative(self, u, mesh, si) -> tuple[np.ndarray, np.ndarray]:
        """Estimate of |x^{(m+1)}| per interval (NTST, n) by differencing the m-th derivative."""
        dm = self.derivative_m(u, mesh, si)
        h = np.diff(self.segment_mesh(mesh, si))
        if self.ntst == 1:
            return np.zeros_like(dm), h
        dd = 2 * np.abs(dm[1:] - dm[:-1]) / (h[:-1] + h[1:])[:, None]  # at interior nodes
        out = np.empty_like(dm)
        out[1:-1] = 0.5 * (dd[:-1] + dd[1:])
        out[0], out[-1] = dd[0], dd[-1]
        return out, h

    def error_estimate(self, u: np.ndarray, mesh: np.ndarray) -> float:
        """Estimated max-norm error of the piecewise polynomial inside intervals.

        ``C_m max_j h_j^{m+1} |x^{(m+1)}|``, with the (m+1)-st derivative from jumps of the
        m-th derivative (as in AUTO); in arc length units of σ (scale by the segment length
        for physical units). Mesh values are more accurate (O(h^{2m})).
        """
        e = 0.0
        for si in range(len(self.layout)):
            d, h = self._higher_derivative(u, mesh, si)
            e = max(e, float(np.max(self.basis.err_const * h[:, None] ** (self.ncol + 1) * d)))
        return e

    def adapted_mesh(self, u: np.ndarray, mesh: np.ndarray) -> np.ndarray:
        """Mesh equidistributing ∫ |x^{(m+1)}|^{1/(m+1)} dσ (AUTO's criterion), per segment."""
        new = np.empty_like(mesh)
        for si in range(len(self.layout)):
            sg = self.segment_mesh(mesh, si)
            d, h = self._higher_derivative(u, mesh, si)
            phi = np.max(d, axis=1) ** (1.0 / (self.ncol + 1))
            mean = float(np.sum(phi * h))
            if not np.isfinite(mean) or mean <= 0:
                new[si * (self.ntst + 1) : (si + 1) * (self.ntst + 1)] = sg
                continue
            phi = np.maximum(phi, 0.1 * mean)  # keep a floor: no interval grows without limit
            cum = np.concatenate([[0.0], np.cumsum(phi * h)])
            target = np.linspace(0, cum[-1], self.ntst + 1)
            ns = np.interp(target, cum, sg)
            ns[0], ns[-1] = 0.0, 1.0
            new[si * (self.ntst + 1) : (si + 1) * (self.ntst + 1)] = ns
        return new

    def remesh(self, vectors: list[np.ndarray], mesh: np.ndarray, new_mesh: np.ndarray
               ) -> list[np.ndarray]:
        """Interpolate unknown vectors (a point, its tangent) from ``mesh`` onto ``new_mesh``."""
        parts: list[list] = [[] for _ in vectors]
        nt = self.ntst
        for si, lay in enumerate(self.layout):
            ns = self.segment_mesh(new_mesh, si)
            sig = np.concatenate([ns, self.stage_sigma(ns).ravel()])
            sg = self.segment_mesh(mesh, si)
            j = np.clip(np.searchsorted(sg, sig, side="right") - 1, 0, nt - 1)
            L = self.basis.values((sig - sg[j]) / (sg[j + 1] - sg[j]))  # shared by all vectors
            for k, v in enumerate(vectors):
                xm, Xs = self.unpack(v, si)
                P = np.concatenate([xm[:-1, None, :], Xs], axis=1)
                vals = np.einsum("ai,ain->an", L, P[j])
                parts[k].append((vals[: nt + 1], vals[nt + 1 :].reshape(nt, self.ncol, lay.n)))
        return [self.pack(p, v[self.n_states_total :]) for p, v in zip(parts, vectors,
                                                                        strict=True)]


class Evaluator:
    """Zero-copy evaluation of residual and Jacobian nonzeros (CasADi buffer API).

    The returned arrays are overwritten by the next call: copy what you keep.
    """

    def __init__(self, coll: Collocation, p_fixed: np.ndarray, mesh: np.ndarray):
        self.coll = coll
        self._u = np.zeros(coll.size)
        self._p = np.array(p_fixed, float)
        self._mesh = np.array(mesh, float)
        self.F = np.zeros(coll.n_equations)
        self.Jnz = np.zeros(coll.residual_jacobian.nnz_out(1))
        self._buf, self._eval = coll.residual_jacobian.buffer()
        for i, a in enumerate((self._u, self._p, self._mesh)):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self.F))
        self._buf.set_res(1, memoryview(self.Jnz))
        self.count = 0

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
        self.count += 1
        return self.F, self.Jnz
