r"""Writhe, twist and linking of discretised rod centrelines and ribbons.

All integrals are evaluated on a piecewise-polynomial representation of the caller's nodal data
(:func:`piecewise_field`): either the caller's own polynomial pieces (``degree=p``: consecutive
groups of ``p + 1`` nodes sharing their end nodes, as in a collocation mesh) or, by default, a
quintic interpolating spline.  Integrals use Gauss--Legendre rules on every piece, so smooth data
give high-order accuracy.

Conventions: ``t`` is the unit tangent, the frame ``(d1, d2, d3 = t)`` is right-handed, and a
quaternion ``q = (q0, q1, q2, q3)`` acts as ``d_i = q e_i q*``.

* :func:`fuller_writhe` -- Fuller's writhe relative to a fixed direction ``a`` (default ``e_z``),
  ``Wr_F = (1/2pi) int (a x t).t' / (1 + a.t) ds``, with the diagnostic ``min(1 + a.t)``.
* :func:`gauss_writhe` -- the Gauss double integral
  ``Wr = (1/4pi) int int (t1 x t2).(R1 - R2) / |R1 - R2|^3``, either of the curve as given
  (``closure="none"``, closed curves) or of the open rod closed by straight half-lines from its ends
  along ``-a`` (at ``s = 0``) and ``+a`` (at ``s = L``) and a planar loop at infinity
  (``closure="axis"``, the magnetic-tweezer closure); the half-line contributions are added in
  closed form and the loop at infinity contributes nothing (see ``docs/rod_theory.md``).
* :func:`twist_from_frame`, :func:`twist_from_quaternion` -- ``Tw = (1/2pi) int (t x d1).d1' ds``.
* :func:`linking_number` -- Gauss linking integral of two disjoint closed curves.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import factorial

import numpy as np
from scipy.interpolate import PPoly, make_interp_spline

__all__ = [
    "Centreline",
    "FullerWrithe",
    "fuller_writhe",
    "fuller_writhe_sampled",
    "gauss_writhe",
    "linking_number",
    "piecewise_field",
    "twist_from_frame",
    "twist_from_quaternion",
]


# ----------------------------------------------------------------------------------------------
# Piecewise-polynomial representation and quadrature
# ----------------------------------------------------------------------------------------------
@lru_cache(maxsize=64)
def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [-1, 1] (cached: monitors need them at every
    point, and numpy recomputes them by an eigenvalue problem on each call)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def piecewise_field(s: np.ndarray, values: np.ndarray, degree: int | None = None) -> PPoly:
    """Piecewise-polynomial interpolant of nodal data.

    Parameters
    ----------
    s : (N,) array
        Strictly increasing parameter (usually arc length) nodes.
    values : (N, d) array
        Nodal values.
    degree : int, optional
        If given, ``N - 1`` must be a multiple of ``degree``; the nodes are read as consecutive
        pieces of ``degree + 1`` nodes sharing their end nodes (a collocation mesh: mesh points
        plus interior nodes), each interpolated by its Lagrange polynomial.  If ``None``, an
        interpolating spline of degree ``min(5, N - 1)`` (not-a-knot) is used.

    Returns
    -------
    scipy.interpolate.PPoly
        Vector-valued piecewise polynomial with ``c.shape == (k + 1, pieces, d)``.
    """
    s = np.asarray(s, dtype=float)
    Y = np.asarray(values, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if s.ndim != 1 or Y.shape[0] != s.size:
        raise ValueError("s must be 1-D and values must have len(s) rows")
    if np.any(np.diff(s) <= 0):
        raise ValueError("s must be strictly increasing")
    N, d = Y.shape
    if degree is not None:
        p = int(degree)
        if p < 1 or (N - 1) % p:
            raise ValueError(f"len(s) - 1 = {N - 1} is not a multiple of degree = {p}")
        K = (N - 1) // p
        c = np.empty((p + 1, K, d))
        for k in range(K):
            xs = s[k * p : k * p + p + 1]
            h = xs[-1] - xs[0]
            u = (xs - xs[0]) / h
            V = np.vander(u, p + 1)  # highest power first
            coef = np.linalg.solve(V, Y[k * p : k * p + p + 1])
            c[:, k, :] = coef / h ** np.arange(p, -1, -1)[:, None]
        return PPoly(c, s[::p].copy(), extrapolate=True)
    k = min(5, N - 1)
    spl = make_interp_spline(s, Y, k=k)
    knots = np.unique(spl.t[k:-k])
    c = np.empty((k + 1, knots.size - 1, d))
    for j in range(k + 1):
        c[k - j] = spl(knots[:-1], nu=j) / factorial(j)
    return PPoly(c, knots, extrapolate=True)


def _gauss_on_pieces(breaks: np.ndarray, nq: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss--Legendre nodes/weights on each piece; also returns the piece index of each node."""
    xg, wg = gauss_legendre(nq)
    a, b = breaks[:-1], breaks[1:]
    h = b - a
    x = (a[:, None] + 0.5 * h[:, None] * (xg[None, :] + 1.0)).ravel()
    w = (0.5 * h[:, None] * wg[None, :]).ravel()
    piece = np.repeat(np.arange(a.size), nq)
    return x, w, piece


@dataclass
class Centreline:
    """A centreline ``R(s)`` (optionally with its own tangent field ``t(s)``), piecewise polynomial.

    Parameters
    ----------
    R : PPoly
        Position, 3 components.
    t : PPoly, optional
        Tangent field (e.g. the unknown ``t`` of a rod BVP).  If ``None``, ``R'`` is used.

    Notes
    -----
    The parameter need not be arc length: every quantity computed here is parametrisation
    invariant (tangents are normalised where the formula needs a unit tangent).
    """

    R: PPoly
    t: PPoly | None = None

    @classmethod
    def from_nodes(
        cls, s: np.ndarray, R: np.ndarray, t: np.ndarray | None = None, degree: int | None = None
    ) -> Centreline:
        """Build from nodal positions (and tangents), see :func:`piecewise_field` for ``degree``."""
        Rp = piecewise_field(s, R, degree)
        tp = None if t is None else piecewise_field(s, t, degree)
        return cls(Rp, tp)

    @property
    def breaks(self) -> np.ndarray:
        """Piece boundaries (those of ``R``)."""
        return self.R.x

    @property
    def degree(self) -> int:
        """Polynomial degree of ``R``."""
        return self.R.c.shape[0] - 1

    def tangent_field(self) -> PPoly:
        """The tangent field used for the single-integral formulas (``t`` if given, else ``R'``)."""
        return self.t if self.t is not None else self.R.derivative()

    def quadrature(self, nq: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss--Legendre nodes, weights and piece indices (``nq`` per piece)."""
        if nq is None:
            nq = max(8, self.degree + 3)
        return _gauss_on_pieces(self.breaks, nq)


def _unit_tangent_and_derivative(t: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangent and its parameter derivative from samples of a (not necessarily unit)
    tangent field and of its derivative."""
    nrm = np.sqrt(np.einsum("ij,ij->i", t, t))
    th = t / nrm[:, None]
    dth = (dt - th * np.einsum("ij,ij->i", th, dt)[:, None]) / nrm[:, None]
    return th, dth


# ----------------------------------------------------------------------------------------------
# Fuller
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FullerWrithe:
    """Result of :func:`fuller_writhe`.

    Attributes
    ----------
    writhe : float
        Fuller's writhe relative to the fixed direction ``a``.
    min_one_plus_cos : float
        ``min (1 + a.t)`` over the quadrature nodes and piece ends; 0 when the tangent reaches
        ``-a``, where Fuller's integrand is singular and the value of ``Wr_F`` jumps by 2.
    s_at_min : float
        Parameter value where the minimum is attained.
    valid : bool
        ``min_one_plus_cos > threshold``.  Near the threshold the integrand is sharply peaked and
        its quadrature loses accuracy as well.
    """

    writhe: float
    min_one_plus_cos: float
    s_at_min: float
    valid: bool


def fuller_writhe(
    curve: Centreline,
    axis: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    *,
    nq: int | None = None,
    threshold: float = 1e-6,
) -> FullerWrithe:
    """Fuller's writhe of an open curve relative to the straight direction ``a``.

    ``Wr_F = (1 / 2 pi) int (a x t) . t' / (1 + a . t) ds``.  For a rod clamped along ``a`` at both
    ends, ``Lk = Tw + Wr_F`` as long as the tangent never passes through ``-a``.

    Parameters
    ----------
    curve : Centreline
        The centreline; its tangent field (``t`` or ``R'``) is normalised before use.
    axis : array_like, optional
        The reference direction ``a`` (normalised).
    nq : int, optional
        Gauss points per piece.
    threshold : float, optional
        ``valid`` is ``min(1 + a.t) > threshold``.

    Returns
    -------
    FullerWrithe
        Writhe and validity diagnostic.
    """
    x, w, _ = curve.quadrature(nq)
    tp = curve.tangent_field()
    xb = curve.breaks
    return fuller_writhe_sampled(x, w, tp(x), tp(x, 1), xb, tp(xb), axis, threshold=threshold)


def fuller_writhe_sampled(
    x: np.ndarray,
    w: np.ndarray,
    t: np.ndarray,
    dt: np.ndarray,
    xb: np.ndarray,
    tb: np.ndarray,
    axis: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    *,
    threshold: float = 1e-6,
) -> FullerWrithe:
    """:func:`fuller_writhe` from samples of the tangent field at the quadrature nodes.

    For callers that evaluate the tangent field themselves (the rod monitors use precomputed
    interpolation weights instead of building a ``PPoly`` at every continuation point).

    Parameters
    ----------
    x, w : (Q,) arrays
        Quadrature nodes and weights.
    t, dt : (Q, 3) arrays
        Tangent field (not necessarily unit) and its parameter derivative at ``x``.
    xb : (B,) array
        Piece ends (extra points for the validity diagnostic).
    tb : (B, 3) array
        Tangent field at ``xb``.
    axis, threshold
        As for :func:`fuller_writhe`.

    Returns
    -------
    FullerWrithe
        As :func:`fuller_writhe`.
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    th, dth = _unit_tangent_and_derivative(t, dt)
    den = 1.0 + th @ a
    # a x t as a product with the cross-product matrix of a (np.cross is slow on small arrays:
    # the rod monitors call this at every continuation point)
    ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    integrand = np.einsum("ij,ij->i", th @ ax.T, dth) / den
    wr = float(w @ integrand) / (2.0 * np.pi)
    denb = 1.0 + (tb / np.sqrt(np.einsum("ij,ij->i", tb, tb))[:, None]) @ a
    allx = np.concatenate([x, xb])
    alld = np.concatenate([den, denb])
    i = int(np.argmin(alld))
    return FullerWrithe(wr, float(alld[i]), float(allx[i]), bool(alld[i] > threshold))


# ----------------------------------------------------------------------------------------------
# Gauss double integral
# ----------------------------------------------------------------------------------------------
def _gauss_kernel(R1, T1, R2, T2):
    """(T1 x T2).(R1 - R2) / |R1 - R2|^3 (broadcasting over leading axes)."""
    r = R1 - R2
    num = np.einsum("...i,...i->...", np.cross(T1, T2), r)
    d2 = np.einsum("...i,...i->...", r, r)
    return num / (d2 * np.sqrt(d2))


@lru_cache(maxsize=64)
def _near_masks(
    npieces: int, nq: int, closed: bool, i0: int, i1: int
) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``i0:i1`` of the mask of node pairs in the same or adjacent pieces (wrapping
    around on a closed curve), and the same relation between pieces ``i0/nq … i1/nq`` and all
    pieces (read-only; cached: the same for every curve with this layout)."""
    pp = np.abs(np.arange(i0 // nq, i1 // nq)[:, None] - np.arange(npieces)[None, :])
    adjacent = pp <= 1
    if closed:
        adjacent |= pp == npieces - 1
    near = np.repeat(np.repeat(adjacent, nq, axis=0), nq, axis=1)
    near.setflags(write=False)
    adjacent.setflags(write=False)
    return near, adjacent


def _plus_stable(d: np.ndarray) -> np.ndarray:
    """|d| + d_z without cancellation (uses rho^2 / (|d| - d_z) when d_z < 0)."""
    nd = np.linalg.norm(d, axis=-1)
    rho2 = d[..., 0] ** 2 + d[..., 1] ** 2
    dz = d[..., 2]
    out = nd + dz
    neg = dz < 0
    out[neg] = rho2[neg] / (nd[neg] - dz[neg])
    return out


def _axis_frame(a: np.ndarray) -> np.ndarray:
    """Rotation matrix whose rows (e1, e2, a) form a right-handed orthonormal basis."""
    a = a / np.linalg.norm(a)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return np.array([e1, e2, a])


def gauss_writhe(
    curve: Centreline,
    closure: str = "axis",
    axis: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    *,
    nq: int | None = None,
    block: int = 256,
    use_tangent_field: bool = False,
    max_nq: int | None = None,
    resolve: float = 5.0,
) -> float:
    """Gauss double-integral writhe, optionally closed along ``a`` for an open rod.

    Parameters
    ----------
    curve : Centreline
        The centreline.  For ``closure="none"`` on a closed curve pass ``R(0) = R(L)``.
    closure : {"axis", "none"}
        ``"axis"``: close by the half-lines ``R(0) - u a`` and ``R(L) + u a`` (``u > 0``) joined by
        a planar loop at infinity; the half-line terms are integrated in closed form (the loop and
        the half-line/half-line pairs contribute nothing).  ``"none"``: the curve as given.
    axis : array_like, optional
        Direction ``a`` of the closure (the clamp axis).
    nq : int, optional
        Gauss points per piece.
    block : int, optional
        Row block size of the pairwise sum (memory ~ ``block * Q * 100`` bytes, ``Q`` nodes).
    use_tangent_field : bool, optional
        Use the curve's separate tangent field instead of ``R'`` (default: ``R'``, which keeps the
        near-diagonal cancellation in the kernel exact).
    max_nq : int, optional
        Refine close pairs of pieces: where two non-adjacent pieces come within ``d`` of each
        other (closest sampled points), the kernel peaks like ``1/d²`` over a width ``~d``, so
        that pair alone is integrated with ``min(max_nq, ⌈resolve · h / d⌉)`` points per piece
        (``h`` the length of the longest piece) when that exceeds ``nq``. Only the few pairs
        near a close approach pay for the fine rule, not the whole double sum.
    resolve : float, optional
        Points per piece length and distance, see ``max_nq``.

    Returns
    -------
    float
        The writhe.

    Notes
    -----
    The kernel behaves like ``|s1 - s2| kappa^2 tau / 12`` at the diagonal: bounded but with a kink,
    which would limit a product Gauss rule to second order.  Pairs in the same piece are therefore
    integrated with the inner rule split at the outer node (smooth on each side), and pairs in
    different pieces with the product rule; this keeps the quadrature's high order.
    """
    if closure not in ("axis", "none"):
        raise ValueError("closure must be 'axis' or 'none'")
    Rp = curve.R
    Tp = curve.tangent_field() if use_tangent_field else Rp.derivative()
    if nq is None:
        nq = max(3, (curve.degree + 1) // 2 + 1)
    x, w, piece = curve.quadrature(nq)
    Rq = Rp(x)
    Tq = Tp(x)
    Q = x.size
    npieces = curve.breaks.size - 1
    scale = float(np.max(np.ptp(Rq, axis=0))) + 1e-300
    closed = np.linalg.norm(Rp(curve.breaks[-1]) - Rp(curve.breaks[0])) < 1e-10 * scale
    # far pairs (pieces not adjacent) by BLAS: (T1 x T2).(R1 - R2) = -(A1.T2 + T1.A2), A = T x R,
    # |R1 - R2|^2 = |R1|^2 + |R2|^2 - 2 R1.R2 (positions centred; rounding ~ eps L^2, harmless at
    # separations >= one piece).
    Rc = Rq - Rq.mean(axis=0)
    A = np.cross(Tq, Rc)
    r2 = np.sum(Rc * Rc, axis=1)
    total = 0.0
    block = max(1, block // nq) * nq  # whole pieces per block: per-pair minima below
    # longest piece in space (the parameter need not be arc length)
    hmax = float(np.max((w * np.linalg.norm(Tq, axis=1)).reshape(npieces, nq).sum(axis=1)))
    refined: list[tuple[int, int, int]] = []  # (piece, piece, points per piece)
    for i0 in range(0, Q, block):
        i1 = min(Q, i0 + block)
        num = -(A[i0:i1] @ Tq.T + Tq[i0:i1] @ A.T)
        d2 = r2[i0:i1, None] + r2[None, :] - 2.0 * (Rc[i0:i1] @ Rc.T)
        near, adjacent = _near_masks(npieces, nq, closed, i0, i1)
        near = near.copy()
        if max_nq is not None and max_nq > nq:
            # closest sampled distance of every pair of pieces (contiguous reductions first)
            pmin = d2.reshape((i1 - i0) // nq, nq, Q).min(axis=1)
            pmin = pmin.reshape((i1 - i0) // nq, npieces, nq).min(axis=2)
            need = resolve * hmax / np.sqrt(np.maximum(pmin, 1e-300))
            fine = (need > nq) & ~adjacent
            for a, b in zip(*np.nonzero(fine), strict=True):
                refined.append((i0 // nq + a, b, int(min(max_nq, np.ceil(need[a, b])))))
            near |= np.repeat(np.repeat(fine, nq, axis=0), nq, axis=1)
        d2[near] = 1.0
        K = num / (d2 * np.sqrt(d2))
        K[near] = 0.0
        total += float(w[i0:i1] @ K @ w)
    for n in sorted({r[2] for r in refined}):  # the close pairs, by the direct kernel
        ia = np.array([r[0] for r in refined if r[2] == n])
        ib = np.array([r[1] for r in refined if r[2] == n])
        xg, wg = gauss_legendre(n)
        lo, hl = curve.breaks[:-1], 0.5 * np.diff(curve.breaks)
        xa = lo[ia, None] + hl[ia, None] * (xg + 1.0)
        xb = lo[ib, None] + hl[ib, None] * (xg + 1.0)
        Kab = _gauss_kernel(
            Rp(xa)[:, :, None, :],
            Tp(xa)[:, :, None, :],
            Rp(xb)[:, None, :, :],
            Tp(xb)[:, None, :, :],
        )
        total += float(np.einsum("pi,pij,pj->", hl[ia, None] * wg, Kab, hl[ib, None] * wg))
    # adjacent pieces: direct kernel (no cancellation), counted twice (symmetric kernel)
    Rk = Rq.reshape(npieces, nq, 3)
    Tk = Tq.reshape(npieces, nq, 3)
    wk = w.reshape(npieces, nq)
    pairs = [(k, k + 1) for k in range(npieces - 1)]
    if closed and npieces > 2:
        pairs.append((npieces - 1, 0))
    if pairs:
        ka = np.array([p[0] for p in pairs])
        kb = np.array([p[1] for p in pairs])
        Kab = _gauss_kernel(
            Rk[ka][:, :, None, :],
            Tk[ka][:, :, None, :],
            Rk[kb][:, None, :, :],
            Tk[kb][:, None, :, :],
        )
        total += 2.0 * float(np.einsum("pi,pij,pj->", wk[ka], Kab, wk[kb]))
    # same-piece pairs: split the inner integral at the outer node
    nqi = nq
    xg, wg = gauss_legendre(nqi)
    a = curve.breaks[piece]
    b = curve.breaks[piece + 1]
    hl = (x - a)[:, None]
    hr = (b - x)[:, None]
    xin = np.concatenate([a[:, None] + 0.5 * hl * (xg + 1), x[:, None] + 0.5 * hr * (xg + 1)], 1)
    win = np.concatenate([0.5 * hl * wg, 0.5 * hr * wg], axis=1)
    Rin = Rp(xin.ravel()).reshape(Q, 2 * nqi, 3)
    Tin = Tp(xin.ravel()).reshape(Q, 2 * nqi, 3)
    Kin = _gauss_kernel(Rq[:, None, :], Tq[:, None, :], Rin, Tin)
    total += float(w @ np.sum(win * Kin, axis=1))
    wr = total / (4.0 * np.pi)
    if closure == "axis":
        A = _axis_frame(np.asarray(axis, dtype=float))
        R0 = Rp(curve.breaks[0]) @ A.T
        RL = Rp(curve.breaks[-1]) @ A.T
        Rl = Rq @ A.T
        Tl = Tq @ A.T
        d0 = Rl - R0
        dL = Rl - RL
        # upper half-line R(L) + u a: int_0^inf (t x a).(d - u a)/|d - u a|^3 du
        #   = (d_x t_y - d_y t_x) / (|d| (|d| - d_z)); lower half-line R(0) - u a (oriented +a):
        #   = (d_x t_y - d_y t_x) / (|d| (|d| + d_z)).
        cL = (dL[:, 0] * Tl[:, 1] - dL[:, 1] * Tl[:, 0]) / (
            np.linalg.norm(dL, axis=1) * _plus_stable(dL * np.array([1.0, 1.0, -1.0]))
        )
        c0 = (d0[:, 0] * Tl[:, 1] - d0[:, 1] * Tl[:, 0]) / (
            np.linalg.norm(d0, axis=1) * _plus_stable(d0)
        )
        wr += float(w @ (cL + c0)) / (2.0 * np.pi)
    return wr


def linking_number(
    c1: Centreline, c2: Centreline, *, nq: int | None = None, block: int = 256
) -> float:
    """Gauss linking integral of two disjoint closed curves.

    ``Lk = (1/4pi) int int (t1 x t2).(R1 - R2)/|R1 - R2|^3 ds1 ds2`` (an integer up to quadrature
    error; the kernel is smooth because the curves are disjoint).

    Parameters
    ----------
    c1, c2 : Centreline
        Closed curves.
    nq : int, optional
        Gauss points per piece.
    block : int, optional
        Row block size.

    Returns
    -------
    float
        The linking number (not rounded).
    """
    x1, w1, _ = c1.quadrature(nq)
    x2, w2, _ = c2.quadrature(nq)
    centre = 0.5 * (c1.R(x1).mean(axis=0) + c2.R(x2).mean(axis=0))
    R1, T1 = c1.R(x1) - centre, c1.R.derivative()(x1)
    R2, T2 = c2.R(x2) - centre, c2.R.derivative()(x2)
    # (T1 x T2).(R1 - R2) = -(A1.T2 + T1.A2), A = T x R (BLAS; the curves are disjoint)
    A1, A2 = np.cross(T1, R1), np.cross(T2, R2)
    r22 = np.sum(R2 * R2, axis=1)
    total = 0.0
    for i0 in range(0, x1.size, block):
        i1 = min(x1.size, i0 + block)
        num = -(A1[i0:i1] @ T2.T + T1[i0:i1] @ A2.T)
        d2 = np.sum(R1[i0:i1] ** 2, axis=1)[:, None] + r22[None, :] - 2.0 * (R1[i0:i1] @ R2.T)
        total += float(w1[i0:i1] @ (num / (d2 * np.sqrt(d2))) @ w2)
    return total / (4.0 * np.pi)


# ----------------------------------------------------------------------------------------------
# Twist
# ----------------------------------------------------------------------------------------------
def twist_from_frame(
    s: np.ndarray,
    t: np.ndarray,
    d1: np.ndarray,
    *,
    degree: int | None = None,
    nq: int | None = None,
) -> float:
    """Twist ``Tw = (1/2pi) int (t x d1) . d1' ds`` of a ribbon.

    Parameters
    ----------
    s : (N,) array
        Parameter nodes.
    t : (N, 3) array
        Tangent (normalised internally).
    d1 : (N, 3) array
        Ribbon/material vector; only its component normal to ``t`` matters (it is projected and
        normalised internally, so interpolation errors in ``|d1|`` and ``d1.t`` do not bias).
    degree : int, optional
        See :func:`piecewise_field`.
    nq : int, optional
        Gauss points per piece.

    Returns
    -------
    float
        The twist.
    """
    tp = piecewise_field(s, t, degree)
    dp = piecewise_field(s, d1, degree)
    if nq is None:
        nq = max(8, tp.c.shape[0] + 2)
    x, w, _ = _gauss_on_pieces(tp.x, nq)
    th, dth = _unit_tangent_and_derivative(tp(x), tp(x, 1))
    d = dp(x)
    dd = dp(x, 1)
    e = d - th * np.sum(d * th, axis=1)[:, None]
    te = np.cross(th, e)
    # e' = d' - (d'.t + d.t') t - (d.t) t'; the t-component drops out of (t x e).e'
    num = np.sum(te * dd, axis=1) - np.sum(d * th, axis=1) * np.sum(te * dth, axis=1)
    return float(w @ (num / np.sum(e * e, axis=1))) / (2.0 * np.pi)


def twist_from_quaternion(
    s: np.ndarray, q: np.ndarray, *, degree: int | None = None, nq: int | None = None
) -> float:
    """Twist of the frame ``d_i = q e_i q*`` of a quaternion field ``q = (q0, q1, q2, q3)``.

    The twist density is the third body component of the Darboux vector,
    ``u3 = 2 (q0 q3' - q3 q0' + q2 q1' - q1 q2') / |q|^2`` (valid for non-normalised ``q``).

    Parameters
    ----------
    s : (N,) array
        Parameter nodes (arc length for a physical twist density; the integral is invariant).
    q : (N, 4) array
        Quaternions, scalar first.  A sign flip ``q -> -q`` between nodes is not allowed (keep the
        field continuous, as a continuation unknown is).
    degree : int, optional
        See :func:`piecewise_field`.
    nq : int, optional
        Gauss points per piece.

    Returns
    -------
    float
        The twist.
    """
    qp = piecewise_field(s, q, degree)
    if nq is None:
        nq = max(8, qp.c.shape[0] + 2)
    x, w, _ = _gauss_on_pieces(qp.x, nq)
    Q = qp(x)
    dQ = qp(x, 1)
    q0, q1, q2, q3 = Q.T
    p0, p1, p2, p3 = dQ.T
    u3 = 2.0 * (q0 * p3 - q3 * p0 + q2 * p1 - q1 * p2) / np.sum(Q * Q, axis=1)
    return float(w @ u3) / (2.0 * np.pi)
