"""The rod monitors' arithmetic as one compiled CasADi function of the collocation unknowns.

:mod:`rodcont.rod.monitors` computes every per-point monitor from a :class:`RodView` in numpy:
about twenty small array operations per monitor, more in all than a Newton iteration. All of it
is fixed arithmetic on the unknowns of one segment: the nodal fields of the view (``NCOL + 1``
equispaced nodes per interval), the centreline by the collocation's own quadrature of ``d3``,
and the Gauss rules of the monitors on every interval. :class:`RodKernel` builds that
arithmetic once per discretisation as a CasADi function of ``(u, mesh, ℓ, K, F, axis)``; one
call gives the nodal fields, the integrals and the half rod's mirror samples. The numpy
functions of :mod:`~rodcont.rod.monitors` stay the reference: tests compare the two to
rounding.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from ..collocation import _BufferedFunction
from ..compiled import compile_function
from .model import directors
from .writhe import gauss_legendre

log = logging.getLogger(__name__)

MIRROR_SAMPLES = 30
"""Samples per interval of the half rod's partner distance (600 on NTST = 20: as dense as the
numpy monitor's uniform 600, and denser where the adapted mesh is fine)."""


@dataclass
class KernelResult:
    """One evaluation: nodal fields ``(N, ·)`` on the segment and its integrals.

    ``twist`` is ``∫ u3 ds / 2π``, ``energy`` ``½ ∫ m·K⁻¹m ds``, ``fuller`` Fuller's
    ``(1/2π) ∫ (e_z × t)·t' / (1 + t·e_z) ds`` (all over the segment); ``fuller_x`` and
    ``fuller_den`` the points (Gauss nodes, then breaks) and values of ``1 + t·e_z``;
    ``hamiltonian`` ``½ m·K⁻¹m + F·t`` at the nodes, ``s`` their arc lengths.
    """

    R: np.ndarray
    t: np.ndarray
    q: np.ndarray
    M: np.ndarray
    twist: float
    energy: float
    fuller: float
    fuller_x: np.ndarray
    fuller_den: np.ndarray
    hamiltonian: np.ndarray
    s: np.ndarray  # arc length of the nodes
    mirror_s: np.ndarray  # MIRROR_SAMPLES points per interval (τ = 0, 1/n, …; not the end)
    mirror_dd: np.ndarray  # |2 P (R − C)|² there (half rod; none on a full rod)


class RodKernel:
    """Compiled monitors of segment ``si`` of a rod discretisation (7 states ``q0…q3, Mx…Mz``).

    The formulas are those of :mod:`rodcont.rod.monitors` on a :class:`RodView`: fields at the
    Gauss points interpolated from the nodal values (``t`` from the nodal ``d3``, as the view
    does), ``p + 2`` points per interval for the twist and the energy, ``max(8, p + 3)`` for
    Fuller's writhe. Built from two functions of one interval mapped over the mesh (the
    centreline increments, then everything else from the interval's start on the centreline):
    expanded for CasADi's virtual machine, or generated as C when the discretisation is
    compiled (:mod:`rodcont.compiled`: loops over the intervals, where the expanded 53k
    instructions as straight-line C would take seconds to compile).
    """

    def __init__(self, coll, si: int = 0, half: bool = False):
        self.coll, self.si = coll, si
        nt, p = coll.ntsts[si], coll.ncol
        seg = coll.bvp.segments[si]
        col = {k: i for i, k in enumerate(seg.states)}
        B = coll.basis
        # ---- one interval: P (p + 1 interval values of q, M), h
        Pq, PM = ca.SX.sym("Pq", p + 1, 4), ca.SX.sym("PM", p + 1, 3)
        h, R0 = ca.SX.sym("h"), ca.SX.sym("R0", 1, 3)
        K, F = ca.SX.sym("K", 3), ca.SX.sym("F", 3)
        a, cz = ca.SX.sym("a", 1, 3), ca.SX.sym("cz")  # symmetry axis, height of its centre
        qs = Pq[1:, :]
        d3s = ca.horzcat(*directors(qs[:, 0], qs[:, 1], qs[:, 2], qs[:, 3])[2])  # (p, 3)
        step = ca.Function("step", [Pq, h], [h * ca.mtimes(ca.DM(B.b).T, d3s)])
        # centreline interval values: R0, stage values R0 + h Σ A_kl d3_l
        PR = ca.vertcat(R0, ca.repmat(R0, p, 1) + h * ca.mtimes(ca.DM(B.A), d3s))
        Ln = ca.DM(B.values(np.append(np.arange(p) / p, 1.0)))  # nodes τ = 0, 1/p, …, 1
        qn, Mn, Rn = ca.mtimes(Ln, Pq), ca.mtimes(Ln, PM), ca.mtimes(Ln, PR)
        Dn = directors(qn[:, 0], qn[:, 1], qn[:, 2], qn[:, 3])
        tn = ca.horzcat(*Dn[2])
        mn = ca.horzcat(*[ca.sum2(Mn * ca.horzcat(*d)) for d in Dn])  # body moments
        Kinv = 1.0 / K
        Hn = 0.5 * ca.mtimes(mn * mn, Kinv) + ca.mtimes(tn, F)
        W = node_weights(p)

        def gauss(nq):  # values and d/ds at nq Gauss points from the nodal values
            xg, wg = gauss_legendre(nq)
            tau = 0.5 * (xg + 1.0)
            V = tau[:, None] ** np.arange(p, -1, -1)[None, :]
            return ca.DM(V @ W[0]), ca.DM(V @ W[1]) / h, 0.5 * h * ca.DM(wg), tau

        G0, G1, wq, _ = gauss(p + 2)  # twist and energy
        Q, dQ = ca.mtimes(G0, qn), ca.mtimes(G1, qn)
        u3 = (
            2.0
            * (Q[:, 0] * dQ[:, 3] - Q[:, 3] * dQ[:, 0] + Q[:, 2] * dQ[:, 1] - Q[:, 1] * dQ[:, 2])
            / ca.sum2(Q * Q)
        )
        Mq = ca.mtimes(G0, Mn)
        Dq = directors(Q[:, 0], Q[:, 1], Q[:, 2], Q[:, 3])
        mq = ca.horzcat(*[ca.sum2(Mq * ca.horzcat(*d)) for d in Dq])
        twist = ca.dot(wq, u3) / (2.0 * np.pi)
        energy = ca.dot(wq, 0.5 * ca.mtimes(mq * mq, Kinv))
        G0, G1, wq, self._tau_f = gauss(max(8, p + 3))  # Fuller, on the unit tangent
        T, dT = ca.mtimes(G0, tn), ca.mtimes(G1, tn)
        nrm = ca.sqrt(ca.sum2(T * T))
        th = T / ca.repmat(nrm, 1, 3)
        dth = (dT - th * ca.repmat(ca.sum2(th * dT), 1, 3)) / ca.repmat(nrm, 1, 3)
        den = 1.0 + th[:, 2]
        fuller = ca.dot(wq, (th[:, 0] * dth[:, 1] - th[:, 1] * dth[:, 0]) / den) / (2.0 * np.pi)
        denb = 1.0 + tn[:, 2] / ca.sqrt(ca.sum2(tn * tn))  # at the nodes; breaks kept below
        # the half rod's partner differences 2 P (R − C) (P = I − a aᵀ, C = cz e_z; see
        # monitors.mirror_distance_half), squared, at MIRROR_SAMPLES points of the interval
        # (only on the half rod: a full rod's partners are not at fixed places of the intervals)
        self.samples = ns = MIRROR_SAMPLES if half else 0
        Ls = ca.DM(B.values(np.arange(ns) / MIRROR_SAMPLES))
        D = ca.mtimes(Ls, PR) - ca.repmat(ca.horzcat(0, 0, cz), ns, 1)
        W = 2.0 * (D - ca.mtimes(ca.mtimes(D, a.T), a))
        fields = ca.horzcat(Rn, tn, qn, Mn)  # (p + 1, 13)
        local = ca.Function(
            "monitors",
            [Pq, PM, h, R0, K, F, a, cz],
            [fields.T, twist, energy, fuller, den, denb[[0, p]], Hn, ca.sum2(W * W)],
        )
        # ---- the segment: map over the intervals
        u = ca.MX.sym("u", coll.size)
        sg = ca.MX.sym("mesh", nt + 1)
        ell, Km, Fm = ca.MX.sym("ell"), ca.MX.sym("K", 3), ca.MX.sym("F", 3)
        am = ca.MX.sym("axis", 1, 3)
        hs = ell * (sg[1:] - sg[:-1]).T
        idx = coll._coeffs[si]  # (nt, p + 1, n): positions of the interval values in u

        def values(names):  # (p + 1, nt c): interval j's block in columns j c … (j + 1) c
            at = idx[:, :, [col[k] for k in names]]  # (nt, p + 1, c)
            # one gather in column-major order (column j c + k, then the row), then reshaped
            return ca.reshape(
                u[np.transpose(at, (0, 2, 1)).ravel().tolist()], p + 1, nt * len(names)
            )

        Vq, VM = values(("q0", "q1", "q2", "q3")), values(("Mx", "My", "Mz"))
        dR = step.map(nt, "serial")(Vq, hs)  # (1, 3 nt)
        ends = ca.cumsum(ca.reshape(dR, 3, nt), 1)  # R at the end of every interval
        Rs = ca.reshape(ca.horzcat(ca.MX.zeros(3, 1), ends[:, : nt - 1]), 1, 3 * nt)
        zend = ends[2, nt - 1]  # R_z at the segment's end
        X, tw, en, fw, dg, db, H, md = local.map(nt, "serial")(Vq, VM, hs, Rs, Km, Fm, am, zend)
        # X: (13, nt (p + 1)): nodes τ = 0 … (p − 1)/p of every interval, then the last τ = 1
        keep = [j * (p + 1) + i for j in range(nt) for i in range(p)] + [nt * (p + 1) - 1]
        Hk = ca.vec(H)[keep]
        dens = ca.vertcat(ca.vec(dg), ca.vec(db[0, :]), db[1, nt - 1])
        self.function = ca.Function(
            "rod_kernel",
            [u, sg, ell, Km, Fm, am],
            [X[:, keep].T, ca.sum2(tw), ca.sum2(en), ca.sum2(fw), dens, Hk, ca.vec(md)],
            ["u", "mesh", "ell", "K", "F", "axis"],
            ["nodes", "twist", "energy", "fuller", "fuller_den", "hamiltonian", "mirror_dd"],
        )
        self.compiled = False
        fn = None
        if getattr(coll, "compiled", False):
            try:
                fn = compile_function(self.function)
                self.compiled = True
            except Exception as e:  # speed only: the virtual machine gives the same numbers
                log.warning("rod monitors not compiled (%s); using CasADi's virtual machine", e)
        self.fn = fn if fn is not None else self.function.expand()
        self._call = _BufferedFunction(self.fn)
        self._positions: tuple = (None, None)

    def __call__(
        self, u: np.ndarray, mesh: np.ndarray, ell: float, K, F, axis=(0.0, 0.0, 0.0)
    ) -> KernelResult:
        sg = self.coll.segment_mesh(mesh, self.si)
        nodes, tw, en, fw, den, H, md = (a.copy() for a in self._call(u, sg, ell, K, F, axis))
        X = nodes.reshape(13, -1).T  # CasADi's column-major nonzeros of the (N, 13) matrix
        s, x, sm = self.positions(sg, ell)
        return KernelResult(
            X[:, 0:3],
            X[:, 3:6],
            X[:, 6:10],
            X[:, 10:13],
            float(tw[0]),
            float(en[0]),
            float(fw[0]),
            x,
            den,
            H,
            s,
            sm,
            md,
        )

    def positions(self, sg: np.ndarray, ell: float) -> tuple[np.ndarray, np.ndarray]:
        """Arc length of the nodes, of Fuller's points (Gauss nodes, then breaks) and of the
        mirror samples on the segment mesh ``sg`` (read-only; cached for the last mesh: it
        changes only when adapted)."""
        key = (sg.tobytes(), ell)
        if self._positions[0] != key:
            p = self.coll.ncol
            s = (
                np.append(
                    (sg[:-1, None] + np.diff(sg)[:, None] * (np.arange(p) / p)).ravel(), sg[-1]
                )
                * ell
            )
            x = ell * (sg[:-1, None] + np.diff(sg)[:, None] * self._tau_f[None, :]).ravel()
            x = np.concatenate([x, ell * sg])
            sm = (
                ell
                * (
                    sg[:-1, None]
                    + np.diff(sg)[:, None] * (np.arange(self.samples) / MIRROR_SAMPLES)
                ).ravel()
            )
            for arr in (s, x, sm):
                arr.setflags(write=False)
            self._positions = (key, (s, x, sm))
        return self._positions[1]


def kernel(coll, si: int = 0, half: bool = False) -> RodKernel:
    """The :class:`RodKernel` of segment ``si`` of a discretisation (kept on it: the kernel
    refers to the discretisation, so a cache beside it would keep both alive); ``half``: the
    symmetric half rod, whose mirror samples it computes too (one formulation per
    discretisation: the first call fixes it)."""
    per = coll.__dict__.setdefault("_rod_kernels", {})
    if si not in per:
        per[si] = RodKernel(coll, si, half)
    return per[si]


@cache
def node_weights(p: int) -> np.ndarray:
    """``W[r]`` maps the values at ``p + 1`` equispaced nodes on ``[0, 1]`` to the monomial
    coefficients (highest power first) of the ``r``-th derivative of their interpolant,
    ``r = 0, 1, 2``; ``W[0]`` is the inverse Vandermonde matrix."""
    Vinv = np.linalg.inv(np.vander(np.linspace(0, 1, p + 1), p + 1))
    D = np.diag(np.arange(p, 0, -1, dtype=float), -1)  # d/dτ on highest-first coefficients
    W = np.stack([Vinv, D @ Vinv, D @ D @ Vinv])
    W.setflags(write=False)
    return W
