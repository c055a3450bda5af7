"""The rod monitors' arithmetic as one compiled CasADi function of the collocation unknowns.

:mod:`rodcont.rod.monitors` computes every per-point monitor from a :class:`RodView` in numpy:
about twenty small array operations per monitor, ~1.3 ms per continuation point in all, more
than a Newton iteration. All of it is fixed arithmetic on the unknowns of one segment: the
nodal fields of the view (``NCOL + 1`` equispaced nodes per interval), the centreline by the
collocation's own quadrature of ``d3``, and the Gauss rules of the monitors on every interval.
:class:`RodKernel` builds that arithmetic once per discretisation as an SX function of
``(u, mesh, ℓ, K, F)``; one call gives the nodal fields and the integrals. The numpy functions
of :mod:`~rodcont.rod.monitors` stay the reference: tests compare the two to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass
from weakref import WeakKeyDictionary

import casadi as ca
import numpy as np

from ..collocation import _BufferedFunction
from .model import directors
from .writhe import gauss_legendre

_KERNELS: WeakKeyDictionary = WeakKeyDictionary()  # Collocation -> {segment: RodKernel}


@dataclass
class KernelResult:
    """One evaluation: nodal fields ``(N, ·)`` on the segment and its integrals.

    ``twist`` is ``∫ u3 ds / 2π``, ``energy`` ``½ ∫ m·K⁻¹m ds``, ``fuller`` Fuller's
    ``(1/2π) ∫ (e_z × t)·t' / (1 + t·e_z) ds`` (all over the segment); ``fuller_x`` and
    ``fuller_den`` the points (Gauss nodes, then breaks) and values of ``1 + t·e_z``;
    ``hamiltonian`` ``½ m·K⁻¹m + F·t`` at the nodes.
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


class RodKernel:
    """Compiled monitors of segment ``si`` of a rod discretisation (7 states ``q0…q3, Mx…Mz``).

    The formulas are those of :mod:`rodcont.rod.monitors` on a :class:`RodView`: fields at the
    Gauss points interpolated from the nodal values (``t`` from the nodal ``d3``, as the view
    does), ``p + 2`` points per interval for the twist and the energy, ``max(8, p + 3)`` for
    Fuller's writhe.
    """

    def __init__(self, coll, si: int = 0):
        self.coll, self.si = coll, si
        nt, p = coll.ntst, coll.ncol
        seg = coll.bvp.segments[si]
        col = {k: i for i, k in enumerate(seg.states)}
        idx = coll._coeffs[si]  # (nt, p + 1, n): positions of the interval values in u
        B = coll.basis
        u = ca.SX.sym("u", coll.size)
        sg = ca.SX.sym("mesh", nt + 1)
        ell, K, F = ca.SX.sym("ell"), ca.SX.sym("K", 3), ca.SX.sym("F", 3)
        h = ell * (sg[1:] - sg[:-1])

        def interval_values(names):  # (nt (p+1), c): rows interval-major, τ = 0, c_1 … c_p
            return ca.horzcat(*[u[idx[:, :, col[k]].ravel().tolist()] for k in names])

        Pq = interval_values(("q0", "q1", "q2", "q3"))
        PM = interval_values(("Mx", "My", "Mz"))
        # centreline: R_{j+1} = R_j + h_j Σ b_k d3_jk, stage values R_j + h_j Σ A_kl d3_jl
        stage_rows = [j * (p + 1) + 1 + k for j in range(nt) for k in range(p)]
        qs = Pq[stage_rows, :]
        d3s = ca.horzcat(*directors(qs[:, 0], qs[:, 1], qs[:, 2], qs[:, 3])[2])  # (nt p, 3)
        rows, Rj = [], ca.SX.zeros(1, 3)
        for j in range(nt):
            Dj = d3s[j * p : (j + 1) * p, :]
            rows += [Rj, ca.repmat(Rj, p, 1) + h[j] * ca.mtimes(ca.DM(B.A), Dj)]
            Rj = Rj + h[j] * ca.mtimes(ca.DM(B.b).T, Dj)
        PR = ca.vertcat(*rows)
        # nodal values: τ = 0, 1/p, … per interval, and τ = 1 of the last
        Ln = B.values(np.append(np.arange(p) / p, 1.0))
        Mn = np.zeros((nt * p + 1, nt * (p + 1)))
        for j in range(nt):
            Mn[j * p : (j + 1) * p, j * (p + 1) : (j + 1) * (p + 1)] = Ln[:-1]
        Mn[-1, -(p + 1) :] = Ln[-1]
        Mn = ca.sparsify(ca.DM(Mn))
        qn, Mom, Rn = ca.mtimes(Mn, Pq), ca.mtimes(Mn, PM), ca.mtimes(Mn, PR)
        Dn = directors(qn[:, 0], qn[:, 1], qn[:, 2], qn[:, 3])
        tn = ca.horzcat(*Dn[2])
        mn = ca.horzcat(*[_dot_rows(Mom, ca.horzcat(*d)) for d in Dn])  # body moments
        Kinv = 1.0 / K
        Hn = 0.5 * ca.mtimes(mn * mn, Kinv) + ca.mtimes(tn, F)

        def gauss_ops(nq):  # values, d/dτ at nq Gauss points per interval from nodal values
            xg, wg = gauss_legendre(nq)
            tau = 0.5 * (xg + 1.0)
            V = tau[:, None] ** np.arange(p, -1, -1)[None, :]
            W = _node_weights(p)
            G0, G1 = np.zeros((nt * nq, nt * p + 1)), np.zeros((nt * nq, nt * p + 1))
            for j in range(nt):
                G0[j * nq : (j + 1) * nq, j * p : j * p + p + 1] = V @ W[0]
                G1[j * nq : (j + 1) * nq, j * p : j * p + p + 1] = V @ W[1]
            hq = ca.repmat(h.T, nq, 1)[:]  # h of every Gauss point, interval-major
            wq = 0.5 * hq * ca.DM(np.tile(wg, nt))
            return ca.sparsify(ca.DM(G0)), ca.sparsify(ca.DM(G1)), hq, wq, tau

        # twist and energy: p + 2 points per interval
        G0, G1, hq, wq, _ = gauss_ops(p + 2)
        Q, dQ = ca.mtimes(G0, qn), ca.mtimes(G1, qn) / ca.repmat(hq, 1, 4)
        u3 = 2.0 * (Q[:, 0] * dQ[:, 3] - Q[:, 3] * dQ[:, 0] + Q[:, 2] * dQ[:, 1]
                    - Q[:, 1] * dQ[:, 2]) / ca.sum2(Q * Q)
        twist = ca.dot(wq, u3) / (2.0 * np.pi)
        Mq = ca.mtimes(G0, Mom)
        Dq = directors(Q[:, 0], Q[:, 1], Q[:, 2], Q[:, 3])
        mq = ca.horzcat(*[_dot_rows(Mq, ca.horzcat(*d)) for d in Dq])
        energy = ca.dot(wq, 0.5 * ca.mtimes(mq * mq, Kinv))
        # Fuller: max(8, p + 3) points per interval, on the unit tangent
        nqf = max(8, p + 3)
        G0, G1, hq, wq, tau = gauss_ops(nqf)
        T, dT = ca.mtimes(G0, tn), ca.mtimes(G1, tn) / ca.repmat(hq, 1, 3)
        nrm = ca.sqrt(ca.sum2(T * T))
        th = T / ca.repmat(nrm, 1, 3)
        dth = (dT - th * ca.repmat(ca.sum2(th * dT), 1, 3)) / ca.repmat(nrm, 1, 3)
        den = 1.0 + th[:, 2]
        fuller = ca.dot(wq, (th[:, 0] * dth[:, 1] - th[:, 1] * dth[:, 0]) / den) / (2.0 * np.pi)
        tb = tn[list(range(0, nt * p + 1, p)), :]
        denb = 1.0 + tb[:, 2] / ca.sqrt(ca.sum2(tb * tb))
        self._tau_f = tau
        self.fn = ca.Function(
            "rod_kernel", [u, sg, ell, K, F],
            [ca.horzcat(Rn, tn, qn, Mom), twist, energy, fuller, ca.vertcat(den, denb), Hn],
            ["u", "mesh", "ell", "K", "F"],
            ["nodes", "twist", "energy", "fuller", "fuller_den", "hamiltonian"])
        self._call = _BufferedFunction(self.fn)

    def __call__(self, u: np.ndarray, mesh: np.ndarray, ell: float, K, F) -> KernelResult:
        sg = self.coll.segment_mesh(mesh, self.si)
        nodes, tw, en, fw, den, H = (a.copy() for a in self._call(u, sg, ell, K, F))
        X = nodes.reshape(13, -1).T  # CasADi's column-major nonzeros of the (N, 13) matrix
        x = ell * (sg[:-1, None] + np.diff(sg)[:, None] * self._tau_f[None, :]).ravel()
        return KernelResult(X[:, 0:3], X[:, 3:6], X[:, 6:10], X[:, 10:13], float(tw[0]),
                            float(en[0]), float(fw[0]), np.concatenate([x, ell * sg]), den, H)


def kernel(coll, si: int = 0) -> RodKernel:
    """The (cached) :class:`RodKernel` of segment ``si`` of a discretisation."""
    per = _KERNELS.setdefault(coll, {})
    if si not in per:
        per[si] = RodKernel(coll, si)
    return per[si]


def _dot_rows(A, B):
    """Row-wise products of two ``(N, 3)`` SX matrices."""
    return ca.sum2(A * B)


def _node_weights(p: int) -> np.ndarray:
    from .monitors import _node_weights as w  # one definition of the view's interpolation

    return w(p)
