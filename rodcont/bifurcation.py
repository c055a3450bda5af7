"""Test functions, location of special points, and branch switching.

* Fold (LP): the continuation parameter's component of the tangent changes sign.
* Branch point (BP): the sign of det [F_u; t^T] changes (from the LU factors, never the raw
  product). The bordered determinant does not change sign at folds, so folds and BPs are told
  apart.
* Events (UZ) and bounds (EP): a monitor or parameter minus a value changes sign.

All are located by regula falsi (Anderson–Björck) in the arclength ``s`` from the last
point before the crossing, each trial point computed by the corrector on the hyperplane
``<u − u_A, t_A>_W = s``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np
from scipy.linalg import lapack

from .nullspace import Bases, nullspace_bases
from .results import Point

__all__ = [
    "Bases",
    "Locator",
    "TestFunction",
    "crossing_tests",
    "locate",
    "nullspace_bases",
    "switching_directions",
]


class Continuer(Protocol):
    """What this module reads of a continuation (:class:`rodcont.continuation.Continuer`
    is one; declared here so that detection does not import the loop)."""

    set: Any
    coll: Any
    ipar: int
    W: np.ndarray
    ev: Any
    bm: Any
    mesh: np.ndarray
    p_fixed: np.ndarray

    def wnorm(self, v: np.ndarray) -> float: ...

    def correct_from(
        self,
        A: Point,
        s: float,
        refactor: bool = False,
        monitors: bool = True,
        near: tuple[float, Point] | None = None,
        bases: bool = True,
        chord: bool = False,
        polish: float = ...,
    ) -> tuple[Any, Point | None]: ...


log = logging.getLogger(__name__)

TestFn = Callable[[Point], float]


Span = tuple[Point, Point, float, float]  # (start, end, arclength of end, offset of start)


AT_START = 1e-6  # of the first step's change: a zero there is the branch's own start


class StopRule(NamedTuple):
    """What a stopping test stands for: a bound on, or a stopping event of, ``name``."""

    kind: str  # "bound" or "event"
    name: str
    value: float
    event: object = None


@dataclass
class TestFunction:
    """A test function that changed sign over a step: what it detects and how to locate it.

    ``fn(point) -> float``; ``stop``: the bound or event that ends the branch at its zero
    (None: it does not); ``span``: where to locate it (None: over the step); ``needs_monitors``:
    its trial points need the monitors; ``exact``: its value is read from the factorisation
    (folds and branch points: trial points are tested at themselves); ``singular``: the system
    is singular at its zero (branch points: see :func:`locate`).
    """

    kind: str
    fn: TestFn
    stop: StopRule | None = None
    span: Span | None = None
    needs_monitors: bool = False

    @property
    def exact(self) -> bool:
        return self.kind in ("LP", "BP")

    @property
    def singular(self) -> bool:
        return self.kind == "BP"


def crossing_tests(cont: Continuer, A: Point, B: Point, skip_bp: bool) -> list[TestFunction]:
    """The test functions that change sign between A and B (``skip_bp``: the step starts a
    branch, whose own start is no branch point nor event)."""
    st = cont.set
    cands: list[TestFunction] = []
    if st.detect_folds and A.tangent[cont.ipar] != 0:
        cands.append(TestFunction("LP", lambda p: float(p.tangent[cont.ipar])))
    sub = []
    if st.detect_branch_points and not skip_bp and A.nullspace is not None:
        sub = _subspace_crossings(cont, A, B)
        cands += [TestFunction("BP", fn, span=span) for fn, span in sub]
    if st.detect_branch_points and not skip_bp and not sub:
        ref = A.logdet
        # relative |det| (capped: only its sign and the secant through it matter)
        cands.append(TestFunction("BP", lambda p: p.bp_sign * math.exp(min(p.logdet - ref, 700.0))))
    params = cont.coll.param_names
    for ev in st.events:
        rule = StopRule("event", ev.monitor, ev.value, ev) if ev.action else None
        cands.append(
            TestFunction(
                ev.kind, _minus(ev.monitor, ev.value), rule, needs_monitors=ev.monitor not in params
            )
        )
    for name, (lo, hi) in st.bounds.items():
        for v in (lo, hi):
            cands.append(
                TestFunction(
                    "EP",
                    _minus(name, v),
                    StopRule("bound", name, v),
                    needs_monitors=name not in params,
                )
            )
    out = []
    for t in cands:
        a, b = (A, B) if t.span is None else t.span[:2]
        fa, fb = t.fn(a), t.fn(b)
        if math.isfinite(fa) and math.isfinite(fb) and fa != 0 and fa * fb <= 0:
            if skip_bp and not t.exact and abs(fa) <= AT_START * abs(fb - fa):
                continue  # a fresh branch starting at this zero (a rebuilt structure's start)
            out.append(t)
    return out


def _reduced_eigs(p: Point, bases: Bases, ref: np.ndarray | None = None):
    """Eigenvalues of the reduced matrix ``G = (Vᵀ M⁻¹ U)⁻¹`` (k × k) at p in the fixed bases
    of the step's start — a smooth Lyapunov–Schmidt-like reduction of M whose eigenvalues pass
    through zero, one per branch point, where M is singular — and its eigenvectors; ordered
    by modulus, or to follow the reference eigenvectors ``ref`` when given."""
    own = p.nullspace
    if bases is own:  # its own bases: diag(1/σ), no solve needed
        if ref is None:
            return 1.0 / bases.sigma, np.eye(len(bases.sigma))  # σ descending: |1/σ| ascending
        H = np.diag(bases.sigma)
    elif (
        own is not None
        and own.warm_H is not None
        and own.warm_V is bases[0]
        and own.warm_U is bases[1]
    ):
        H = own.warm_H  # computed with the point's own bases
    elif p.fac is None:
        raise RuntimeError("factorisation of the point was released before its test")
    else:
        V, U = bases[0], bases[1]
        H = V.T @ p.fac.solve(U)
    w, Y = _eig(H)
    w = 1.0 / w  # G = H⁻¹: the same eigenvectors, inverse eigenvalues
    if ref is None:
        order = np.argsort(np.abs(w))
        return w[order], Y[:, order]
    overlap = np.abs(ref.conj().T @ (Y / np.linalg.norm(Y, axis=0)))
    order = np.argmax(overlap, axis=1)
    return w[order], Y[:, order]


def _eig(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and unit right eigenvectors of a small real matrix by LAPACK's ``dgeev``
    (a sixth of ``np.linalg.eig``'s cost on 2 × 2); complex pairs as numpy returns them."""
    wr, wi, _, vr, info = lapack.dgeev(np.asarray(H, float), compute_vl=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgeev failed ({info})")
    if not np.any(wi):
        return wr, vr
    w = wr + 1j * wi
    Y = vr.astype(complex)
    for j in np.flatnonzero(wi > 0):  # columns j, j+1 hold re, im of the pair's vectors
        Y[:, j] = vr[:, j] + 1j * vr[:, j + 1]
        Y[:, j + 1] = vr[:, j] - 1j * vr[:, j + 1]
    return w, Y / np.linalg.norm(Y, axis=0)


MAX_SPLITS = 3  # halvings of a step whose reduced eigenvalues turn complex


def _subspace_crossings(
    cont: Continuer, A: Point, B: Point, offset: float = 0.0, depth: int = 0
) -> list[tuple[TestFn, Span]]:
    """One test function per reduced eigenvalue that changes sign between A and B, with the
    span to locate it in.

    Where reduced eigenvalues at B, in A's bases, are not real (two of them close: the bases
    drift too far over the step to tell them apart) and their real parts changed sign, the
    step is halved at a converged midpoint carrying its own bases, up to :data:`MAX_SPLITS`
    times; the halves are tested on their own."""
    bases = A.nullspace
    assert bases is not None  # the caller's condition, and the halves' (converged with bases)
    wa, Ya = _reduced_eigs(A, bases)
    wb, _ = _reduced_eigs(B, bases, Ya)
    ds = float((cont.W * A.tangent) @ (B.u - A.u))  # B's arclength on A's hyperplanes
    unreal = np.abs(wb.imag) > 1e-6 * np.abs(wb)
    if depth < MAX_SPLITS and np.any(unreal & (wa.real * wb.real < 0)):
        _, P = cont.correct_from(A, 0.5 * ds, refactor=True, monitors=False)
        if P is not None and P.nullspace is not None:
            log.debug("reduced eigenvalues not real over steps %d-%d: step halved", A.step, B.step)
            return _subspace_crossings(cont, A, P, offset, depth + 1) + _subspace_crossings(
                cont, P, B, offset + 0.5 * ds, depth + 1
            )
    out: list[tuple[TestFn, Span]] = []
    for i in range(len(wa)):
        real = abs(wa[i].imag) <= 1e-6 * abs(wa[i]) and abs(wb[i].imag) <= 1e-6 * abs(wb[i])
        if real and wa[i].real * wb[i].real < 0:

            def fn(p: Point, i: int = i) -> float:
                return float(_reduced_eigs(p, bases, Ya)[0][i].real)

            out.append((fn, (A, B, ds, offset)))
    return out


def merge_coincident(found: list, ds: float) -> list:
    """Branch points located at the same place (two eigenvalues at once) are one point of
    multiplicity two: symmetry makes it double, and simple switching does not apply."""
    out: list = []
    for item in sorted(found, key=lambda f: f[0]):
        if (
            out
            and item[1] == "BP"
            and out[-1][1] == "BP"
            and abs(item[0] - out[-1][0]) <= 1e-6 * max(ds, 1e-12)
        ):
            out[-1][2].multiplicity += 1
            continue
        out.append(item)
    return out


def _minus(name: str, value: float) -> TestFn:
    """``point ↦ (parameter or monitor name) − value``."""

    def fn(p: Point) -> float:
        return (p.params[name] if name in p.params else p.monitors[name]) - value

    return fn


@dataclass(frozen=True)
class Locator:
    """What locating a zero needs from the continuation, as plain callables.

    ``trial(s, near)``: the converged point on the hyperplane at arclength ``s`` from the
    step's start (predicted from ``near = (s_P, P)``, a converged point, if given; None if the
    corrector fails); ``combine(points, weights)``: the point ``Σ wᵢ pointᵢ`` (states and
    tangents; a branch point's interpolation); ``monitors(point)``: its monitors;
    ``tolerance``: the arclength tolerance [EPSS].
    """

    trial: Callable[[float, tuple[float, Point] | None], Point | None]
    combine: Callable[[list[Point], np.ndarray], Point]
    monitors: Callable[[Point], dict[str, float]]
    tolerance: float


def locate(
    loc: Locator,
    A: Point,
    B: Point,
    ds: float,
    fn: TestFn,
    max_iterations: int = 60,
    warm: bool = True,
    singular: bool = False,
) -> tuple[float, Point | None]:
    """Zero of ``fn`` between A (s = 0) and B (s = ds) by regula falsi with the
    Anderson–Björck weighting (superlinear, the bracket kept).

    Returns the arclength and the trial point with the smallest |fn|. The trials come from
    ``loc.trial`` (for folds and branch points tested on a factorisation at the converged
    point itself, not at the last Newton iterate, whose error ~ the tolerance would blur the
    zeros of the determinant and of the tangent; a monitor's zero does not need it). At a
    branch point the corrector cannot converge arbitrarily close to the singular point: once
    the bracket is tiny a failed trial ends the search with the best point so far.

    With ``warm``, each trial starts from the converged point nearest in s (the last trials then
    converge in one iteration); not at branch points, where a hyperplane near the crossing cuts
    both branches and a start off the arriving tangent may converge onto the other one.

    With ``singular`` (branch points) the system is singular at the zero itself: a trial at a
    distance δ from it is conditioned like 1/δ, and the corrector's accepted points there lose
    accuracy the tighter the tolerance asks (seen: state errors 1e-6 at δ ~ 1e-9). The search
    then stops at :data:`NODE_SPACING` × |ds| and the point is interpolated from four
    well-conditioned ones around the zero (:func:`_zero_from_nodes`).
    """
    lo, flo, hi, fhi = 0.0, fn(A), ds, fn(B)
    if fhi == 0:
        return hi, B
    best, best_s, best_f, side = B, hi, abs(fhi), 0
    s_prev, stalled = hi, 0
    known = [(0.0, A), (ds, B)]  # converged points on the hyperplanes of A
    scale = max(abs(flo), abs(fhi))
    h = NODE_SPACING * abs(ds)
    tol = max(loc.tolerance, 0.1 * h) if singular else loc.tolerance
    interpolate = singular and h > 0
    while True:
        for _ in range(max_iterations):
            s = (lo * fhi - hi * flo) / (fhi - flo)
            if not lo < s < hi:
                s = 0.5 * (lo + hi)
            # start from the converged point nearest in s: late trials then converge at once
            near = min(known, key=lambda k: abs(k[0] - s)) if warm else None
            P = loc.trial(s, near)
            if P is None and hi - lo > 1e-6 * abs(ds):  # far from converged: bisect instead
                s = 0.5 * (lo + hi)
                P = loc.trial(s, None)
            if P is None:
                if hi - lo > 1e-6 * abs(ds):
                    log.warning(
                        "location failed: corrector does not converge near s=%.3g "
                        "(between steps %d and %d)",
                        s,
                        A.step,
                        B.step,
                    )
                    return s, None
                break
            fs = fn(P)
            P.fac = None  # trial points are tested once: release their factorisation
            known.append((s, P))
            best_f_before = best_f
            if abs(fs) < best_f:
                best, best_s, best_f = P, s, abs(fs)
            if fs * fhi > 0:  # the end kept twice in a row gets its value scaled down
                m = 1.0 - fs / fhi
                hi, fhi = s, fs
                if side == -1:
                    flo *= m if m > 0 else 0.5
                side = -1
            elif fs * flo > 0:
                m = 1.0 - fs / flo
                lo, flo = s, fs
                if side == 1:
                    fhi *= m if m > 0 else 0.5
                side = 1
            else:
                break
            stalled = stalled + 1 if abs(fs) > 0.5 * best_f_before else 0
            if hi - lo <= tol or abs(fs) <= 1e-15 * scale or abs(s - s_prev) <= tol or stalled >= 3:
                break  # bracket or step below tolerance, or the test at its noise level
            s_prev = s
        if not interpolate:
            break
        interpolate = False
        found = _zero_from_nodes(loc, fn, best_s, h, known)
        if found is not None:
            best_s, best = found
            break
        # the nodes failed (a corrector, or no real root): trials to the full tolerance
        log.warning(
            "branch point near s=%.6g (between steps %d and %d): interpolation "
            "nodes failed; located by trials to the tolerance instead",
            best_s,
            A.step,
            B.step,
        )
        tol, stalled = loc.tolerance, 0
    if not best.monitors:
        best.monitors = loc.monitors(best)
    return best_s, best


NODE_SPACING = 3e-3  # of the span: nodes around a singular zero (see _zero_from_nodes)


def _zero_from_nodes(
    loc: Locator, fn: TestFn, s0: float, h: float, known: list
) -> tuple[float, Point] | None:
    """The zero of ``fn`` near ``s0`` and the point there, by cubic interpolation through four
    points at ``s0 + h (−3/2, −1/2, 1/2, 3/2)``: none of them is closer than ~h/2 to the
    singular point, so each is converged to the tolerance, and the interpolation error is
    O(h⁴) in the zero and in the state (the branch is smooth through a branch point).

    The spacing (:data:`NODE_SPACING`) was measured on the pinned elastica's secondary branch
    point: 1e-4 of the step gave state errors of 2e-8 (conditioning), 3e-2 parameter errors
    of 3e-12 (interpolation); 3e-3 gives 2e-13 and 2e-11."""
    xs = np.array([-1.5, -0.5, 0.5, 1.5])
    nodes, values = [], []
    for x in xs:
        s = s0 + x * h
        P = loc.trial(s, min(known, key=lambda k: abs(k[0] - s)))
        if P is None:
            log.debug("node at s=%.6g of a singular zero did not converge", s)
            return None
        values.append(fn(P))
        P.fac = None
        nodes.append(P)
    roots = np.roots(np.polyfit(xs, values, 3))
    real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots))].real
    real = real[np.abs(real) <= 1.5]
    if real.size == 0:
        log.debug("no zero of the cubic through the nodes near s=%.6g", s0)
        return None
    x = float(real[np.argmin(np.abs(real))])
    w = np.array(
        [np.prod([(x - xs[j]) / (xs[i] - xs[j]) for j in range(4) if j != i]) for i in range(4)]
    )  # Lagrange weights at x
    return s0 + x * h, loc.combine(nodes, w)


def switching_directions(cont: Continuer, bp: Point, both: bool = False) -> list[np.ndarray]:
    """Tangent(s) of the branch crossing the arriving one at a located simple branch point.

    The kernel of F_u at the BP is spanned by the arriving tangent t and a second vector φ;
    the algebraic branching equation ψ·F''[αt + βφ]² = 0 (ψ the left kernel vector) gives the
    crossing branch's direction αt + βφ (β = 1, α the root other than the arriving branch;
    α = 0 at a symmetry-breaking pitchfork). Returns the direction(s) normalised in the
    continuation norm.
    """
    coll, W = cont.coll, cont.W
    if bp.multiplicity > 1:
        log.warning(
            "%s is a branch point of multiplicity %d (symmetry): the crossing branches "
            "form a family; switching along one kernel direction",
            bp.label,
            bp.multiplicity,
        )
    t = bp.tangent
    _, Jnz = cont.ev(bp.u)
    fac = cont.bm.factor(Jnz, W * t)
    rng = np.random.default_rng(12345)
    phi = rng.standard_normal(coll.size)
    psi = rng.standard_normal(coll.size)
    for _ in range(3):  # inverse iteration: the bordered matrix is nearly singular here
        phi = fac.solve(phi)
        phi /= np.linalg.norm(phi)
        psi = fac.solve(psi, transpose=True)
        psi /= np.linalg.norm(psi)
    phi -= (phi @ (W * t)) * t
    phi /= cont.wnorm(phi)
    psi = psi[:-1]
    d2 = coll.second_derivative()
    args = (bp.u, cont.p_fixed, cont.mesh)

    def q(v, w):
        return float(psi @ np.array(d2(*args, v, w)).ravel())

    a, b, c = q(t, t), q(t, phi), q(phi, phi)
    disc = b * b - a * c
    if disc < 0 or abs(b) < 1e-12 * max(abs(a), abs(c), 1e-300):
        log.warning(
            "branching equation degenerate at %s (a=%.3g b=%.3g c=%.3g): "
            "using the kernel direction transverse to the branch",
            bp.label,
            a,
            b,
            c,
        )
        alpha = 0.0
    else:
        alpha = c / (-b - np.copysign(np.sqrt(disc), b))  # the root away from the old branch
    d = alpha * t + phi
    d /= cont.wnorm(d) * _orientation(cont, d)
    log.info("%s: branching equation a=%.3g b=%.3g c=%.3g -> alpha=%.3g", bp.label, a, b, c, alpha)
    return [d, -d] if both else [d]


def _orientation(cont: Continuer, d: np.ndarray) -> float:
    """±1 making the side of a branch point deterministic: the kernel vector's sign comes
    from inverse iteration from a fixed random vector, so it can flip with any change of the
    discretisation (a moved mesh, another NTST). The largest free-parameter component of the
    direction (the continuation parameter excepted) is made positive, which does not depend
    on the mesh; without one, the weighted mean of the states (∫ (1 + σ) x dσ over every
    state, nonzero on symmetric and antisymmetric modes alike)."""
    n = cont.coll.n_states_total
    p = d[n + 1 :]
    if p.size and np.abs(p).max() > 1e-6 * np.abs(d).max():
        return float(np.sign(p[np.argmax(np.abs(p))]))
    ramp = cont.coll.unknown_sigma(cont.mesh)  # σ of every state unknown, u order
    value = float(cont.W[:n] @ ((1.0 + ramp) * d[:n]))
    return -1.0 if value < 0 else 1.0
