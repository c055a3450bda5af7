"""Two-parameter continuation: curves of folds and branch points in a second parameter.

A located fold (``LP``) or simple branch point (``BP``) of a problem F(u, p₁, p₂) = 0 is a
point where the Jacobian F_u (u: the states and the free parameters q, at fixed p₁ and p₂)
is singular. The curve of such points is followed as the solutions of the extended BVP
(AUTO's and Moore–Spence's)::

    F(x, q; p₁, p₂) = 0,    F_u(x, q) · (v, dq) = 0,    Σ_seg ∫ |v|² dσ + |dq|² = 1,

built from the problem itself: every segment gets the states v (the null vector) with the
linearised right-hand side, every condition and integral its linearisation, and one integral
normalises v. The extended problem is regular at a fold and at a symmetry-breaking
pitchfork (such as the straight rod's buckling on the symmetric half rod), so its Jacobian is
never factorised at a singular point; it is an ordinary BVP, continued in p₂ with p₁, q and
dq free: its CSV has both parameters and every monitor of the problem. A fold of the curve
with respect to p₂ (the test function of its own continuation) is a cusp (``CP``) on a
fold curve.

    ext = singular_point_bvp(prob, "P", free=["Q"])   # then continue ext in p₂
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from .bvp import BVP, EndValues, ProblemError
from .collocation import Collocation
from .profiles import profile_of
from .results import Point
from .solution import Solution

log = logging.getLogger(__name__)

PREFIX = "v_"  # the null vector's states: v_<state>; its free-parameter part: d_<parameter>


def _dname(q: str) -> str:
    return f"d_{q}"


def singular_point_bvp(bvp: BVP, parameter: str, free: Sequence[str]) -> BVP:
    """The extended BVP of the singular points of ``bvp`` (folds in ``parameter``, simple
    branch points) whose unknowns besides the states are ``free`` (e.g. a reaction force).

    Returns a BVP with states ``x`` and ``v_x`` per segment, the free parameters ``free`` and
    ``d_<q>``, ``parameter`` free too (``free`` of the result: ``[parameter, *free,
    *d_free]``; the second parameter is the continuation parameter of the run), and the
    original monitors, evaluated on the original problem.
    """
    if any(seg.algebraic for seg in bvp.segments):
        raise ProblemError(
            "two-parameter continuation: segments with algebraic unknowns are not supported yet"
        )
    free = [q for q in free if q != parameter]
    names = list(bvp.parameters)
    dq = [_dname(q) for q in free]
    for d in dq:
        if d in bvp.parameters:
            raise ProblemError(f"two-parameter continuation: parameter name {d!r} is taken")
    ext = BVP(
        f"{bvp.name}_singular",
        parameters={**bvp.parameters, **dict.fromkeys(dq, 0.0)},
        free=[parameter, *free, *dq],
        metadata={**bvp.metadata, "singular_point_of": bvp.name, "point_types": {"LP": "CP"}},
    )  # a fold of a fold curve: a cusp
    psym = ca.SX.sym("p", len(names))
    pd = {n: psym[i] for i, n in enumerate(names)}
    qidx = [names.index(q) for q in free]

    def qvec(p):  # the free parameters' directions from the extended parameters
        return ca.vertcat(*[p[d] for d in dq]) if dq else ca.SX(0, 1)

    def pvec(p):
        return ca.vertcat(*[p[n] for n in names])

    for seg in bvp.segments:
        n = seg.n
        xs, s_sym = ca.SX.sym("x", n), ca.SX.sym("s")
        xd = {nm: xs[i] for i, nm in enumerate(seg.states)}
        f = ca.vertcat(*seg.rhs(s_sym, xd, pd))
        ell = seg.length(pd) if callable(seg.length) else ca.SX(seg.length)
        qs = ca.vertcat(*[psym[i] for i in qidx]) if qidx else ca.SX(0, 1)
        fx, fq = ca.jacobian(f, xs), ca.jacobian(f, qs)
        lq = ca.jacobian(ell, qs)  # a length that depends on a free parameter
        lin = ca.Function(f"lin_{seg.name}", [s_sym, xs, psym], [f, fx, fq, ell, lq])

        def rhs(s, x, p, seg=seg, lin=lin):
            X = ca.vertcat(*[x[nm] for nm in seg.states])
            V = ca.vertcat(*[x[PREFIX + nm] for nm in seg.states])
            f_, fx_, fq_, ell_, lq_ = lin(s, X, pvec(p))
            dqv = qvec(p)
            dv = ca.mtimes(fx_, V)
            if dq:
                dv += ca.mtimes(fq_, dqv) + f_ * (ca.mtimes(lq_, dqv) / ell_)
            return [f_[i] for i in range(seg.n)] + [dv[i] for i in range(seg.n)]

        def guess(sigma, p, seg=seg):
            raise ProblemError(
                f"segment {seg.name!r} of the singular-point problem needs a "
                "guess from a located point (start_guess)"
            )

        ext.add_segment(
            seg.name,
            seg.states + [PREFIX + x for x in seg.states],
            rhs,
            length=seg.length,
            guess=guess,
        )

    # conditions: the originals and their linearisations in (end values, q)
    segs = [(s.name, s.states) for s in bvp.segments]
    a_sym = {nm: {x: ca.SX.sym(f"a_{nm}_{x}") for x in st} for nm, st in segs}
    b_sym = {nm: {x: ca.SX.sym(f"b_{nm}_{x}") for x in st} for nm, st in segs}
    ends = [a_sym[nm][x] for nm, st in segs for x in st] + [
        b_sym[nm][x] for nm, st in segs for x in st
    ]
    endv = ca.vertcat(*ends)
    qs = ca.vertcat(*[psym[i] for i in qidx]) if qidx else ca.SX(0, 1)
    for c in bvp.conditions:
        rows = c.fn(EndValues(a_sym), EndValues(b_sym), pd)
        g = ca.vertcat(*(rows if isinstance(rows, list | tuple) else [rows]))
        lin = ca.Function(
            f"lin_{c.name}", [endv, psym], [g, ca.jacobian(g, endv), ca.jacobian(g, qs)]
        )

        def cond(a, b, p, lin=lin):
            E = ca.vertcat(
                *[a[nm, x] for nm, st in segs for x in st]
                + [b[nm, x] for nm, st in segs for x in st]
            )
            dE = ca.vertcat(
                *[a[nm, PREFIX + x] for nm, st in segs for x in st]
                + [b[nm, PREFIX + x] for nm, st in segs for x in st]
            )
            g_, gE, gq = lin(E, pvec(p))
            dg = ca.mtimes(gE, dE) + (ca.mtimes(gq, qvec(p)) if dq else 0)
            return [g_[i] for i in range(g_.numel())] + [dg[i] for i in range(dg.numel())]

        ext.add_conditions(c.name, cond)

    for itg in bvp.integrals:
        ext.add_integral(itg.name, itg.fn, itg.segments)
        _add_linear_integral(ext, bvp, itg, pd, psym, names, qidx, dq, qvec, pvec)

    ext.add_integral("normalise", _norm_integrand(bvp, dq))
    _wrap_monitors(ext, bvp, parameter, free)
    return ext


def _norm_integrand(bvp: BVP, dq: list[str]):
    """``h`` with ``Σ_seg ∫ h ds = Σ_seg ∫ |v|² ds + |dq|² − 1`` (physical arc length, so that
    the integrand needs no segment of its own; ``L``, the total length, may depend on the
    parameters)."""

    def h(s, x, p):
        total = sum(seg.length(p) if callable(seg.length) else seg.length for seg in bvp.segments)
        vv = sum(v**2 for k, v in x.items() if k.startswith(PREFIX))
        d2 = sum(p[d] ** 2 for d in dq) if dq else 0
        return vv + (d2 - 1.0) / total

    return h


def _add_linear_integral(ext, bvp, itg, pd, psym, names, qidx, dq, qvec, pvec) -> None:
    """The linearisation of ``Σ ∫ h(s, x, p) ds = 0`` in (x, q) (ds = ℓ dσ: a length that
    depends on q contributes h ℓ_q/ℓ)."""
    lins: dict[tuple[str, ...], tuple[Any, ca.Function]] = {}
    for seg in bvp.segments:
        if itg.segments is not None and seg.name not in itg.segments:
            continue
        if tuple(seg.states) in lins and (
            callable(seg.length) or callable(lins[tuple(seg.states)][0].length)
        ):
            # the integrand cannot tell these segments apart, and their lengths differ
            raise ProblemError(
                f"two-parameter continuation: integral {itg.name!r} over "
                f"segments with the same states and variable lengths "
                f"({seg.name!r}) is not supported yet"
            )
        xs, s_sym = ca.SX.sym("x", seg.n), ca.SX.sym("s")
        hx = itg.fn(s_sym, {nm: xs[i] for i, nm in enumerate(seg.states)}, pd)
        ell = seg.length(pd) if callable(seg.length) else ca.SX(seg.length)
        qs = ca.vertcat(*[psym[i] for i in qidx]) if qidx else ca.SX(0, 1)
        lins[tuple(seg.states)] = (
            seg,
            ca.Function(
                f"lin_{itg.name}_{seg.name}",
                [s_sym, xs, psym],
                [hx, ca.jacobian(hx, xs), ca.jacobian(hx, qs), ell, ca.jacobian(ell, qs)],
            ),
        )

    def dh(s, x, p):
        seg, lin = next(
            v for k, v in lins.items() if all(PREFIX + st in x for st in k) and len(x) == 2 * len(k)
        )
        X = ca.vertcat(*[x[nm] for nm in seg.states])
        V = ca.vertcat(*[x[PREFIX + nm] for nm in seg.states])
        h_, hx_, hq_, ell_, lq_ = lin(s, X, pvec(p))
        out = ca.mtimes(hx_, V)
        if dq:
            out += ca.mtimes(hq_, qvec(p)) + h_ * ca.mtimes(lq_, qvec(p)) / ell_
        return out

    ext.add_integral(f"d_{itg.name}", dh, itg.segments)


def _wrap_monitors(ext: BVP, bvp: BVP, parameter: str, free: list[str]) -> None:
    """The problem's monitors on the extended problem, evaluated on the original problem's
    discretisation (built once per extended discretisation) at the point's states."""
    cache: dict[int, Collocation] = {}

    def original(sol) -> Solution:
        key = id(sol.coll)
        if key not in cache:
            cache.clear()
            cache[key] = Collocation(bvp, list(sol.coll.ntsts), sol.coll.ncol, [parameter, *free])
        oc = cache[key]
        parts = []
        for si in range(len(bvp.segments)):
            xm, Xs = sol.coll.unpack(sol.u, si)
            n = bvp.segments[si].n
            parts.append((xm[:, :n], Xs[:, :, :n]))
        u = oc.pack(parts, np.array([sol.params[f] for f in oc.free]))
        return Solution(oc, u, oc.param_vector(sol.params), sol.mesh, dict(sol.params))

    for m in bvp.monitors:

        def on_original(sol, fn=m.fn) -> float:
            return fn(original(sol))

        ext.add_monitor(m.name, on_original, m.at_labels_only)


def kernel_vector(cont, pt: Point) -> np.ndarray:
    """A null vector (v, dq) of F_u at a located fold or branch point (its continuation-
    parameter component removed), normalised as the extended problem's integral."""
    ipar = cont.ipar
    if pt.type == "LP":
        v = pt.tangent.copy()
    else:  # a branch point: the kernel of the bordered matrix at the point, by inverse
        _, Jnz = cont.ev(pt.u)  # iteration (as the branch switching), less its t-part
        fac = cont.bm.factor(Jnz, cont.W * pt.tangent)
        phi = np.random.default_rng(5).standard_normal(cont.coll.size)
        for _ in range(4):
            phi = fac.solve(phi)
            phi /= np.linalg.norm(phi)
        t = pt.tangent
        v = phi - (phi[ipar] / t[ipar]) * t if abs(t[ipar]) > 1e-12 else phi
    v[ipar] = 0.0
    return v


def start_guess(cont, pt: Point, ext: BVP) -> BVP:
    """Give the extended problem's segments the located point's states and its null vector
    (from :func:`kernel_vector`, scaled to the normalisation), and its parameters."""
    coll = cont.coll
    v = kernel_vector(cont, pt)
    prof_x = cont.solution(pt).profile()
    prof_v = profile_of(coll, v, pt.mesh, pt.params)
    nstate = coll.n_states_total
    vv = Solution(coll, v, cont.p_fixed, pt.mesh, pt.params).integral(
        lambda s, x, p: sum(a**2 for a in x.values())
    )  # ∫ |v|² ds, as the extended norm
    scale = float(np.sqrt(vv + sum(v[nstate + k] ** 2 for k in range(1, len(coll.free)))))
    for k, f in enumerate(coll.free[1:], start=1):
        ext.parameters[_dname(f)] = float(v[nstate + k] / scale)
    for name, value in pt.params.items():
        ext.parameters[name] = value
    for seg in ext.segments:

        def guess(sigma, p, name=seg.name):
            X = prof_x.at_sigma(sigma, name)
            V = prof_v.at_sigma(sigma, name) / scale
            return np.vstack([X, V]).T

        seg.guess = guess
    return ext
