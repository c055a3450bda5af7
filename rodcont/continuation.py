"""The pseudo-arclength loop: tangent predictor, corrector, step control, detection, events.

One :class:`Continuer` serves one discretisation (problem × mesh size × free parameters); it can
follow any number of branches (the first one and those switched onto at branch points).
"""

from __future__ import annotations

import bisect
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from . import bifurcation
from .collocation import Collocation, Evaluator
from .correctors import POLISH, CorrectorResult
from .diagnostics import start_hint
from .events import Event
from .linalg import SingularMatrix, blas_single_threaded
from .profiles import profile_of
from .results import Branch, Point, ResultWriter, Stop
from .solution import Solution
from .solvers import bordered_solver

log = logging.getLogger(__name__)

FACTOR_TESTS = ("LP", "BP")  # tests read from the factorisation: the tangent, det, bases


class ContinuationError(RuntimeError):
    """A run that cannot start (e.g. the starting point does not converge)."""


@dataclass
class Settings:
    """Continuation settings (AUTO names in brackets).

    Attributes
    ----------
    parameter
        Continuation parameter [ICP(1)].
    ds, ds_min, ds_max
        Initial, smallest and largest arclength step [DS, DSMIN, DSMAX]; the sign of ``ds``
        gives the direction of the parameter at the start.
    max_steps
        Steps per branch [NMX].
    bounds
        ``{name: (lo, hi)}`` for parameters or monitors; leaving them ends the branch at a
        located end point [RL0, RL1, UZSTOP].
    events
        Located user points [UZR].
    theta
        Weight of the free parameters in the arclength norm [THL].
    adapt_every
        Mesh redistribution every k steps, 0 = fixed mesh [IAD].
    error_tolerance
        Warn when the collocation error estimate exceeds it.
    bp_test
        ``"determinant"``: sign of det [F_u; t^T] (cheap; misses two branch points inside one
        step, and double ones). ``"subspace"``: reduce the bordered matrix onto its
        ``nullspace_dimension`` smallest singular directions (fixed over a step) and follow
        the reduced eigenvalues, one per branch point, so that close pairs are told apart and
        double points (symmetry) are seen; costs about 6 k extra solves per point.
    locate_tolerance
        Arclength tolerance for locating special points [EPSS].
    chord
        The corrector's second iteration reuses the first one's factorisation
        (:class:`~rodcont.correctors.NewtonCorrector`): one factorisation per point instead
        of two. The point's tangent and tests then come from its predicted point; where a
        fold or branch-point test changes sign they are recomputed at the points themselves
        (:meth:`Continuer._detect`), and located points are always tested on a
        factorisation at themselves.
    """

    parameter: str
    ds: float = 0.01
    ds_min: float = 1e-7
    ds_max: float = 0.5
    max_steps: int = 100
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    detect_folds: bool = True
    detect_branch_points: bool = True
    theta: float = 1.0
    adapt_every: int = 3
    error_tolerance: float = 1e-3
    locate_tolerance: float = 1e-10
    step_growth: float = 1.5
    bp_test: str = "determinant"
    nullspace_dimension: int = 2
    chord: bool = True


@dataclass(frozen=True)
class SwitchSettings:
    """Settings of the branches followed from a branch point (:meth:`Continuer.switch`);
    those left ``None`` are the run's.

    Attributes
    ----------
    ds, ds_max, max_steps
        First and largest step and the number of steps on each switched branch.
    bounds
        Replace the run's bounds on the switched branches.
    side
        ``"positive"``: the crossing branch's direction oriented as
        :func:`~rodcont.bifurcation.switching_directions` makes it deterministic (its largest
        free-parameter component positive, else the states' weighted mean); ``"negative"``:
        the opposite side; ``"both"``: one branch each way.
    """

    ds: float | None = None
    ds_max: float | None = None
    max_steps: int | None = None
    bounds: dict[str, tuple[float, float]] | None = None
    side: str = "positive"

    def __post_init__(self):
        if self.side not in ("positive", "negative", "both"):
            raise ValueError(
                f"switch side must be 'positive', 'negative' or 'both', got {self.side!r}"
            )

    def applied_to(self, run: Settings) -> Settings:
        """A copy of the run's settings with these in place."""
        changes = {
            k: getattr(self, k)
            for k in ("ds", "ds_max", "max_steps", "bounds")
            if getattr(self, k) is not None
        }
        return replace(run, **changes)


@dataclass
class Stats:
    steps: int = 0
    newton_iterations: int = 0
    failed_steps: int = 0
    continuation_s: float = 0.0


def not_observable(name: str, parameters, monitors) -> str | None:
    """Why ``name`` cannot bound a run or be an event (None if it can): it must be a
    parameter or a per-point monitor; labels-only monitors are never evaluated at ordinary
    points."""
    per_point = list(parameters) + [m.name for m in monitors if not m.at_labels_only]
    if name in per_point:
        return None
    if any(m.name == name for m in monitors):
        return (
            f"{name!r} is computed at labelled points only and cannot bound a run or be "
            f"an event; per-point ones: {per_point}"
        )
    return f"{name!r} is neither a parameter nor a per-point monitor; known: {per_point}"


class Continuer:
    """Follows branches of one discretised problem.

    Parameters
    ----------
    coll
        The discretisation (its first free parameter is the continuation parameter).
    corrector
        A :class:`~rodcont.correctors.NewtonCorrector` or ``IpoptCorrector``.
    settings
        Step control, bounds, events.
    params
        Values of all parameters (free ones are starting values).
    writer
        Where results go as they are computed.
    mesh
        Starting mesh (uniform if omitted).
    """

    def __init__(
        self,
        coll: Collocation,
        corrector,
        settings: Settings,
        params: dict[str, float],
        writer: ResultWriter | None = None,
        mesh: np.ndarray | None = None,
        stats: Stats | None = None,
    ):
        self.coll, self.corr = coll, corrector
        # the problem's own events (e.g. a contact entering) join the run's
        own = [e for e in coll.bvp.events if e not in settings.events]
        self.set = replace(settings, events=list(settings.events) + own) if own else settings
        self.writer = writer or ResultWriter(None, {})
        self.p_fixed = coll.param_vector(params)
        self.mesh = coll.uniform_mesh() if mesh is None else np.array(mesh, float)
        self.ev = Evaluator(coll, self.p_fixed, self.mesh)
        self.bm = bordered_solver(coll)
        self.corr.setup(coll, self.ev, self.bm)
        self.stats = stats if stats is not None else Stats()  # shared by a run's problems
        self.ipar = coll.n_states_total  # index of the continuation parameter in u
        self._warned_error = False
        self._set_weights()
        self.monitor_names = [m.name for m in coll.bvp.monitors if not m.at_labels_only]
        if settings.parameter != coll.free[0]:
            raise ValueError(
                f"Settings.parameter {settings.parameter!r} must be the "
                f"discretisation's first free parameter (free: {coll.free})"
            )
        self._check_observable(self.set)

    def _check_observable(self, settings: Settings) -> None:
        for name in list(settings.bounds) + [e.monitor for e in settings.events]:
            why = not_observable(name, self.coll.param_names, self.coll.bvp.monitors)
            if why:
                raise ValueError(f"bounds/events: {why}")

    # ------------------------------------------------------------------------------------
    def _set_weights(self) -> None:
        self.W = self.coll.norm_weights(self.mesh, self.set.theta)

    def use_mesh(self, mesh: np.ndarray) -> None:
        """Make ``mesh`` the current one (evaluator input and arclength weights)."""
        self.mesh = np.array(mesh, float)
        self.ev.set_mesh(self.mesh)
        self._set_weights()

    def wnorm(self, v: np.ndarray) -> float:
        return float(np.sqrt(v @ (self.W * v)))

    def solution(self, pt: Point) -> Solution:
        return Solution(self.coll, pt.u, self.p_fixed, pt.mesh)

    def monitors(
        self,
        u: np.ndarray,
        mesh: np.ndarray,
        labels_only: bool = False,
        params: dict[str, float] | None = None,
    ) -> dict[str, float]:
        """Monitors evaluated at every point, or (``labels_only``) those kept for labels."""
        sol = Solution(self.coll, u, self.p_fixed, mesh, params)
        out = {}
        for m in self.coll.bvp.monitors:
            if m.at_labels_only != labels_only:
                continue
            try:
                out[m.name] = float(m.fn(sol))
            except Exception as e:  # a broken monitor must not kill the run
                log.warning("monitor %r failed: %s", m.name, e)
                out[m.name] = float("nan")
        return out

    # ------------------------------------------------------------------------------------
    def _finish(
        self,
        u: np.ndarray,
        t_border: np.ndarray,
        fac,
        iterations: int,
        ds: float,
        step: int,
        warm: tuple | None = None,
        monitors: bool = True,
        bases: bool = True,
    ) -> Point:
        """Tangent, test functions and monitors of a converged point (``warm``: bases that
        start the subspace test's, e.g. the previous point's; no monitors for trial points of
        a location that needs none, no bases of their own for trial points, which are tested
        in the bases of the step's start)."""
        if fac is None:
            _, Jnz = self.ev(u)
            fac = self.bm.factor(Jnz, self.W * t_border)
        rhs = np.zeros(self.coll.size)
        rhs[-1] = 1.0
        t = fac.solve(rhs)
        t /= self.wnorm(t)
        sign, logdet = fac.slogdet()
        params = self.coll.all_params(u, self.p_fixed)
        err = self.coll.error_estimate(u, self.mesh)
        pt = Point(
            step=step,
            u=u.copy(),
            tangent=t,
            mesh=self.mesh.copy(),
            params=params,
            monitors=self.monitors(u, self.mesh, params=params) if monitors else {},
            ds=ds,
            iterations=iterations,
            error=err,
            tests={"fold": float(t[self.ipar]), "bp_sign": sign, "bp_logdet": logdet},
        )
        if self.set.bp_test == "subspace":
            pt.fac = fac  # the subspace test needs it; released once the step is tested
            if bases:
                pt.nullspace = bifurcation.nullspace_bases(
                    fac,
                    warm,
                    self.set.nullspace_dimension,
                    self.coll.size,
                    refresh_left=step % 2 == 0,
                )
        return pt

    def correct_from(
        self,
        A: Point,
        s: float,
        refactor: bool = False,
        monitors: bool = True,
        near: tuple[float, Point] | None = None,
        bases: bool = True,
        chord: bool = False,
        polish: float = POLISH,
    ) -> tuple[CorrectorResult, Point | None]:
        """Predictor A + s t_A (or, given ``near = (s_P, P)``, a converged point P of the
        hyperplane s_P: P + (s − s_P) t_A), corrector on the hyperplane <u − u_A, t_A>_W = s;
        with ``refactor`` the tests use a factorisation at the converged point itself;
        ``chord`` and ``polish`` as :meth:`~rodcont.correctors.NewtonCorrector.correct`."""
        wt = self.W * A.tangent
        s0, P0 = near if near is not None else (0.0, A)
        res = self.corr.correct(P0.u + (s - s0) * A.tangent, A.u, wt, s, chord, polish)
        self.stats.newton_iterations += res.iterations
        if not res.converged:
            return res, None
        try:
            fac = None if refactor else res.factor
            pt = self._finish(
                res.u, A.tangent, fac, res.iterations, s, A.step + 1, A.nullspace, monitors, bases
            )
        except SingularMatrix as e:
            res.converged, res.message = False, f"singular at converged point ({e})"
            return res, None
        pt.s = A.s + s
        pt.exact = refactor or res.exact
        return res, pt

    # ------------------------------------------------------------------------------------
    @blas_single_threaded
    def start(self, u_guess: np.ndarray, direction: float = 1.0) -> Point:
        """Correct a guess at fixed continuation parameter and orient the tangent."""
        e = np.zeros(self.coll.size)
        e[self.ipar] = 1.0 / self.set.theta  # border row W e = e_par: fixes the parameter
        res = self.corr.correct(u_guess, u_guess, self.W * e, 0.0)
        self.stats.newton_iterations += res.iterations
        if not res.converged:
            raise ContinuationError(
                f"starting point does not converge ({res.message}); check the parameters "
                f"and the problem's starting guess{start_hint(self, res.u)}"
            )
        pt = self._finish(res.u, e, res.factor, res.iterations, 0.0, 0)
        if np.sign(pt.tangent[self.ipar]) != np.sign(direction) and pt.tangent[self.ipar] != 0:
            # the branch-point tests (det sign, the subspace bases) depend on the border's
            # orientation: retest with the reversed tangent as border, as every later point
            # is tested with its predecessor's tangent (else a false BP on the first step)
            pt = self._finish(res.u, -pt.tangent, None, res.iterations, 0.0, 0)
        return pt

    @blas_single_threaded
    def point(self, u: np.ndarray, mesh: np.ndarray, tangent: np.ndarray) -> Point:
        """A point from a saved solution (a restart): tested and monitored on ``mesh``, which
        becomes the current one, with the given tangent (normalised)."""
        self.use_mesh(mesh)
        pt = self._finish(np.asarray(u, float), tangent, None, 0, 0.0, 0)
        pt.tangent = tangent / self.wnorm(tangent)
        return pt

    def _label(self, br: Branch, pt: Point, kind: str) -> None:
        # a problem may name its special points (on a curve of folds, a fold is a cusp)
        kind = self.coll.bvp.metadata.get("point_types", {}).get(kind, kind)
        pt.type = kind
        pt.label = self.writer.new_label(kind)
        pt.monitors.update(self.monitors(pt.u, pt.mesh, labels_only=True))
        br.special.append(pt)
        profile = profile_of(self.coll, pt.u, pt.mesh, pt.params) if self.writer.out else None
        self.writer.add_special(br, pt, profile.arrays() if profile else None)
        log.info(
            "%s at %s = %.12g (branch %d, step %d)",
            pt.label,
            self.set.parameter,
            pt.params[self.set.parameter],
            br.id,
            pt.step,
        )

    def _columns(self) -> list[str]:
        return (
            ["step", "label", "type"]
            + self.coll.param_names
            + self.monitor_names
            + [
                "ds",
                "newton_iterations",
                "error_estimate",
                "arclength",
                "test_fold",
                "test_bp_sign",
                "test_bp_logdet",
            ]
        )

    # ------------------------------------------------------------------------------------
    @blas_single_threaded
    def follow(
        self,
        start: Point,
        parent: str | None = None,
        label_start: bool = True,
        progress: Callable[[Point], None] | None = None,
    ) -> Branch:
        """Follow a branch from ``start`` (whose tangent gives the direction).

        ``progress`` is called with every accepted point. BLAS runs single-threaded meanwhile
        (see :func:`~rodcont.linalg.single_threaded_blas`), as in :meth:`start` and
        :meth:`switch`."""
        self._warned_error = False  # warn once per branch
        br = Branch(self.writer.next_branch_id(), self.coll.free, self.set.parameter, parent)
        self.writer.open_branch(br, self._columns())
        t0 = time.perf_counter()
        self.use_mesh(start.mesh)
        A = start
        if label_start:
            self._label(br, A, "EP")
        br.points.append(A)
        written = 0

        def write(last_s: float) -> None:  # rows up to arclength last_s, in order
            nonlocal written
            while written < len(br.points) and br.points[written].s <= last_s:
                self.writer.add_point(br, br.points[written])
                written += 1

        ds = min(abs(self.set.ds), self.set.ds_max)
        fresh = parent is not None  # tests at a branch point itself are meaningless
        before = None  # the previous step's start and whether it skipped BP tests
        try:
            for _ in range(self.set.max_steps):
                if before is not None:  # a zero found late is inserted after before's point
                    write(before[0].s)
                B, ds_used = self._step(A, ds)
                if B is None:
                    msg = (
                        f"step size below ds_min={self.set.ds_min:g} at "
                        f"{self.set.parameter}={A.params[self.set.parameter]:.10g}"
                    )
                    if not A.exact:  # no next step will re-test A
                        self._record(br, self._look_back(A, before), A, abs(A.ds))
                    self._label(br, A, "MX")
                    br.stop = Stop("min_step", msg, A.label)
                    break
                self.stats.steps += 1
                stop = self._detect(br, A, B, ds_used, fresh, before)
                before = (A, fresh)
                A.fac = None
                fresh = False
                if stop is not None:
                    br.stop = stop
                    break
                br.points.append(B)
                if progress:
                    progress(B)
                if B.step % 50 == 0:
                    log.info(
                        "branch %d: step %d, %s = %.8g, ds = %.3g",
                        br.id,
                        B.step,
                        self.set.parameter,
                        B.params[self.set.parameter],
                        ds_used,
                    )
                self._check_error(B)
                ds = self._next_ds(ds_used, B.iterations)
                if self._adapts(B.step):
                    B = self._adapt(B)
                A = B
            else:
                if not A.exact:
                    self._record(br, self._look_back(A, before), A, abs(A.ds))
                self._label(br, A, "EP")
                br.stop = Stop("max_steps", f"max_steps={self.set.max_steps} reached", A.label)
        except BaseException as e:  # solver error or Ctrl-C: say so, keep what was computed
            br.stop = Stop("interrupted", f"interrupted: {type(e).__name__}: {e}")
            raise
        finally:
            write(np.inf)
            self.stats.continuation_s += time.perf_counter() - t0
            self.writer.close_branch(br)
        log.info("branch %d: %d points, stopped: %s", br.id, len(br.points), br.stop_reason)
        return br

    def _step(self, A: Point, ds: float) -> tuple[Point | None, float]:
        # the subspace test re-converges an adapted point (exactly), which would leave no
        # approximate test to reveal a zero it hid: such a step ends with Newton
        chord = self.set.chord and not (self.set.bp_test == "subspace" and self._adapts(A.step + 1))
        while ds >= self.set.ds_min:
            res, B = self.correct_from(A, ds, chord=chord)
            if B is not None and self._acceptable(A, B):
                return B, ds
            self.stats.failed_steps += 1
            log.debug(
                "step from step %d failed (%s); ds %.3g -> %.3g",
                A.step,
                res.message if B is None else "tangent turned",
                ds,
                ds / 2,
            )
            ds /= 2
        return None, ds

    def _acceptable(self, A: Point, B: Point) -> bool:
        """Reject steps whose tangent turns by more than ~80° (branch jumping)."""
        return float(A.tangent @ (self.W * B.tangent)) > 0.15

    def _next_ds(self, ds: float, iterations: int) -> float:
        """Grow after easy corrections, shrink after hard ones (3 iterations is the norm for a
        quadratically converging Newton from a tangent predictor, so it still grows a little)."""
        if iterations <= 2:
            ds *= self.set.step_growth
        elif iterations == 3:
            ds *= 1.0 + 0.5 * (self.set.step_growth - 1.0)
        elif iterations >= 5:
            ds *= 0.5
        return min(max(float(ds), self.set.ds_min), self.set.ds_max)  # not np.clip: scalars

    def _check_error(self, pt: Point) -> None:
        if pt.error > self.set.error_tolerance and not self._warned_error:
            self._warned_error = True
            log.warning(
                "collocation error estimate %.2e exceeds error_tolerance %.1e at step "
                "%d: increase ntst/ncol (results beyond this point may be inaccurate)",
                pt.error,
                self.set.error_tolerance,
                pt.step,
            )

    def _adapts(self, step: int) -> bool:
        """Whether the mesh is adapted at the point of this step."""
        return bool(self.set.adapt_every) and step % self.set.adapt_every == 0

    def _carried(self, P: Point) -> Point:
        """A copy of P with its point and tangent interpolated from its mesh onto the current
        one (tests kept, factorisation dropped)."""
        u, t = self.coll.remesh([P.u, P.tangent], P.mesh, self.mesh)
        return Point(
            **{
                **P.__dict__,
                "u": u,
                "tangent": t / self.wnorm(t),
                "mesh": self.mesh.copy(),
                "fac": None,
            }
        )

    def _adapt(self, B: Point) -> Point:
        """Redistribute the mesh and interpolate the point and its tangent. For the subspace
        test the point is re-converged and re-tested on the new mesh, so that the next step
        compares points of one discretisation."""
        if B.error < 1e-12:  # e.g. a trivial branch: equidistributing rounding noise is harmful
            return B
        new = self.coll.adapted_mesh(B.u, self.mesh)
        if np.abs(new - self.mesh).max() < 1e-3 / max(self.coll.ntsts):
            return B
        old = self.mesh
        self.use_mesh(new)
        C = self._carried(B)
        if self.set.bp_test != "subspace":
            # the determinant's sign is continuous in the mesh: keep the point's test values
            # and interpolate its tangent (no refactorisation; if approximate, they are made
            # exact on the new mesh when needed)
            return C
        u, t = C.u, C.tangent
        # the reduced matrices of the subspace test need a converged point on the new mesh;
        # its bases start from B's right basis carried over (one round instead of two)
        assert B.nullspace is not None  # a step's point, with bases under the subspace test
        V = np.column_stack(self.coll.remesh(list(B.nullspace[0].T), old, new))
        res = self.corr.correct(u, u, self.W * t, 0.0)
        self.stats.newton_iterations += res.iterations
        if not res.converged:  # keep the old mesh rather than lose the branch
            log.debug("re-convergence on the adapted mesh failed (%s); mesh kept", res.message)
            self.use_mesh(old)
            return B
        pt = self._finish(res.u, t, res.factor, B.iterations, B.ds, B.step, warm=(V, None))
        pt.s, pt.label, pt.type = B.s, B.label, B.type
        if float(pt.tangent @ (self.W * t)) < 0:
            pt.tangent = -pt.tangent
        return pt

    # ------------------------------------------------------------------------------------
    def _detect(
        self,
        br: Branch,
        A: Point,
        B: Point,
        ds: float,
        skip_bp: bool,
        before: tuple[Point, bool] | None = None,
    ) -> Stop | None:
        """Find, locate and record special points between A and B; return the stop if one of
        them ends the branch.

        A point corrected by chord steps has its tangent and tests from its predicted point
        (``exact`` False), which may lie on the other side of a zero when the point is within
        about the predictor's error of it. Where such a fold or branch-point test, or a
        stopping one, changes sign, A and B are re-tested at themselves first; a zero that
        A's approximate test hid (between ``before``'s point and A: the previous step) is then
        located too, and inserted before A."""
        found = self._crossings(A, B, ds, skip_bp, 0.0)
        if found is None:  # an approximate test changed sign: test again, exactly
            hidden = not A.exact  # the last step tested A's approximation
            self._make_exact(A)
            self._make_exact(B)
            found = self._crossings(A, B, ds, skip_bp, 0.0)
            assert found is not None  # A and B exact now
            if hidden:
                found += self._look_back(A, before)
        return self._record(br, found, A, abs(ds))

    def _look_back(self, A: Point, before: tuple[Point, bool] | None) -> list:
        """Folds and branch points that A's approximate tests hid in the step that ended at
        A (from ``before``'s point, carried onto A's mesh if A was adapted); A is made
        exact. Entries as :meth:`_crossings`, their arclength from A (negative)."""
        if before is None:
            return []
        P, skip = before
        log.debug("re-testing behind step %d (its test was approximate)", A.step)
        self._make_exact(A)
        if not np.array_equal(P.mesh, self.mesh):  # A was adapted: P onto A's mesh
            P = self._carried(P)
            P.exact = False  # its tests are the old mesh's
        self._make_exact(P)
        back = float((self.W * P.tangent) @ (A.u - P.u))
        hidden = self._crossings(P, A, back, skip, -back, FACTOR_TESTS)
        assert hidden is not None  # P and A exact
        P.fac = None
        if hidden:
            log.debug(
                "%s hidden by step %d's approximate test: located before it",
                "/".join(k for _, k, _, _ in hidden),
                A.step,
            )
        return hidden

    def _record(self, br: Branch, found: list, A: Point, ds: float = 0.0) -> Stop | None:
        """Label and insert (in arclength order) the special points ``found`` around the
        step's start A; the stop if one of them ends the branch."""
        for s, kind, pt, rule in bifurcation.merge_coincident(found, ds):  # by arclength
            pt.s = A.s + s
            self._label(br, pt, kind)
            bisect.insort(br.points, pt, key=lambda p: p.s)  # a zero before A goes before A
            if rule is not None:
                return Stop(
                    rule.kind,
                    f"{pt.label} reached ({rule.kind} {rule.name} = {rule.value:.10g})",
                    pt.label,
                    rule.name,
                    rule.value,
                    rule.event,
                )
        return None

    def _crossings(
        self,
        A: Point,
        B: Point,
        ds: float,
        skip_bp: bool,
        offset: float,
        kinds: tuple[str, ...] | None = None,
    ) -> list | None:
        """The special points located between A and B as (arclength from the step's start
        offset by ``offset``, kind, point, stop rule or None), each point's ``ds`` its
        arclength from A;
        None, before locating anything, if A or B has approximate tests and a fold,
        branch-point or stopping test changes sign (a stop would end the branch before the
        next step could re-test B)."""
        tests = bifurcation.crossing_tests(self, A, B, skip_bp)
        if kinds is not None:
            tests = [t for t in tests if t.kind in kinds]
        if not (A.exact and B.exact) and any(t.exact or t.stop for t in tests):
            return None
        found = []
        for t in tests:
            log.debug("%s test changes sign between steps %d and %d", t.kind, A.step, B.step)
            a, b, length, off = (A, B, ds, 0.0) if t.span is None else t.span
            s, pt = bifurcation.locate(
                self._locator(a, t), a, b, length, t.fn, warm=not t.singular, singular=t.singular
            )
            if pt is not None:
                pt.ds = off + s
                found.append((offset + off + s, t.kind, pt, t.stop))
        return found

    def _locator(self, A: Point, test) -> bifurcation.Locator:
        """Location of ``test``'s zero on the hyperplanes of A, as plain callables."""

        def trial(s: float, near: tuple[float, Point] | None) -> Point | None:
            return self.correct_from(
                A,
                s,
                refactor=test.exact,
                monitors=test.needs_monitors,
                near=near,
                bases=False,
                chord=self.set.chord,
                polish=0.0,
            )[1]

        return bifurcation.Locator(
            trial, self._combine, lambda p: self.monitors(p.u, p.mesh), self.set.locate_tolerance
        )

    def _combine(self, points: list[Point], w: np.ndarray) -> Point:
        """``Σ wᵢ pointᵢ`` in state and tangent (points of one mesh), its tests from the
        point of largest weight: a branch point interpolated from points around it, where no
        factorisation is taken (the matrix is singular there)."""
        u = sum(wi * p.u for wi, p in zip(w, points, strict=True))
        t = sum(wi * p.tangent for wi, p in zip(w, points, strict=True))
        t = t / self.wnorm(t)
        ref = points[int(np.argmax(np.abs(w)))]
        return Point(
            **{
                **ref.__dict__,
                "u": u,
                "tangent": t,
                "params": self.coll.all_params(u, self.p_fixed),
                "monitors": {},
                "error": self.coll.error_estimate(u, ref.mesh),
                "fac": None,
                "nullspace": None,
                "exact": True,
                "tests": {**ref.tests, "fold": float(t[self.ipar])},
            }
        )

    def _make_exact(self, P: Point) -> None:
        """Give P (in place) its tangent and tests from a factorisation at P itself."""
        if P.exact:
            return
        Q = self._finish(
            P.u, P.tangent, None, P.iterations, P.ds, P.step, P.nullspace, monitors=False
        )
        P.tangent, P.tests = Q.tangent, Q.tests
        P.nullspace, P.fac, P.exact = Q.nullspace, Q.fac, True

    @blas_single_threaded
    def switch(
        self,
        bp: Point,
        both: bool = False,
        settings: SwitchSettings | None = None,
        follow: Callable[..., Branch] | None = None,
    ) -> list[Branch]:
        """Follow the branch(es) crossing at the located branch point ``bp``.

        Parameters
        ----------
        bp
            A located branch point (type ``BP``) of a branch of this Continuer.
        both
            Shorthand for ``SwitchSettings(side="both")``.
        settings
            Steps, bounds and side of the switched branches; the run's :class:`Settings`
            object itself is never changed.
        follow
            Follows each switched branch (``follow(start, parent=, label_start=)``; default
            :meth:`follow`): a :class:`~rodcont.run.Run` passes its own, which goes on
            through structure changes.
        """
        follow = follow or self.follow
        sw = settings or SwitchSettings()
        if both:
            sw = replace(sw, side="both")
        run_settings = self.set
        first = min(
            abs(sw.ds if sw.ds is not None else run_settings.ds),
            sw.ds_max if sw.ds_max is not None else run_settings.ds_max,
        )
        if first < run_settings.ds_min:
            raise ValueError(
                f"switch: first step {first:g} (min of |ds| and ds_max) is below "
                f"ds_min = {run_settings.ds_min:g}"
            )
        self.set = sw.applied_to(run_settings)
        try:
            self._check_observable(self.set)
            self.use_mesh(bp.mesh)
            dirs = bifurcation.switching_directions(self, bp, sw.side == "both")
            if sw.side == "negative":
                dirs = [-d for d in dirs]
            branches = []
            for d in dirs:
                d = d.copy()
                d[self.ipar] = 0.0 if abs(d[self.ipar]) < 1e-9 else d[self.ipar]  # no LP
                start = Point(
                    **{
                        **bp.__dict__,
                        "tangent": d,
                        "label": "",
                        "type": "",
                        "s": 0.0,
                        "step": 0,
                        "monitors": dict(bp.monitors),
                    }
                )
                branches.append(follow(start, parent=bp.label, label_start=False))
        finally:
            self.set = run_settings
        return branches
