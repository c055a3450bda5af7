"""Correctors for the pseudo-arclength system ``F(u) = 0, <u − u_prev, t_prev>_W = ds``.

Both return the converged point and, when they have one, the factorisation of the bordered
matrix ``[F_u; (W t_prev)^T]`` at (or within the tolerance of) that point, reused for the tangent
and the branch-point test function.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .collocation import Collocation, Evaluator
from .linalg import BorderedSolver, SingularMatrix

log = logging.getLogger(__name__)

POLISH = 1e-3  # a chord point's estimated error (rate |Δu₂|) above this times tol is polished


@dataclass
class CorrectorResult:
    u: np.ndarray
    converged: bool
    iterations: int
    message: str = ""
    factor: Any = None  # factorisation of the bordered matrix near u
    exact: bool = True  # factor at the last iterate (False: at the first, a chord step since)


class NewtonCorrector:
    """Damped Newton with a direct solve of the bordered system.

    Converged when ``max|Δu| ≤ tol (1 + max|u_pred|)`` (AUTO's EPSU/EPSL in one number; 1e-8 by
    default: convergence is quadratic, so the point itself is far more accurate, and located
    points are re-tested on a factorisation at the converged point), or when the next step
    quadratic convergence predicts (|Δu_k|² / |Δu_{k−1}|) is, or, from the third iteration,
    when the residual stalls at rounding level (ill-conditioned near a branch point).

    With ``chord`` (:meth:`correct`), the second iteration reuses the first one's factorisation
    (a chord step; the later ones are Newton steps again): one factorisation fewer per point,
    the same number of iterations (the second step is the Newton step to first order, so the
    same test accepts it), and one factorisation per point in all from a tangent predictor.
    The test then predicts the chord's next step (rate × |Δu₂|, rate = |Δu₂| / |Δu₁|), which is
    also the accepted point's error; where that exceeds :data:`POLISH` × tol, one more chord
    step, not counted, brings it to the accuracy a Newton step leaves (~ rate² |Δu₂|): about
    half the points on the rod's buckled branch need it. The factorisation returned is then
    the first iterate's (``exact`` False).
    """

    name = "newton"

    def __init__(self, tolerance: float = 1e-8, max_iterations: int = 8, max_halvings: int = 4):
        self.tol, self.max_it, self.max_halvings = tolerance, max_iterations, max_halvings

    def setup(self, coll: Collocation, evaluator: Evaluator, bordered: BorderedSolver) -> None:
        self.coll, self.ev, self.bm = coll, evaluator, bordered

    def correct(
        self, u_pred, u_prev, wt, ds, chord: bool = False, polish: float = POLISH
    ) -> CorrectorResult:
        """Correct ``u_pred`` onto ``F = 0`` and the hyperplane ``<u − u_prev, wt> = ds``
        (``polish``: a chord point whose estimated error exceeds ``polish`` × tol gets the
        polishing step; 0 for every chord point)."""
        u = u_pred.copy()
        G = np.empty(self.coll.size)
        fac, gnorm_old, du, last_step = None, np.inf, None, np.inf
        fresh = True  # fac is at the current iterate (a Newton step, not a chord step)
        scale = 1.0 + _inf_norm(u_pred)  # size of u for the relative step test

        def residual():  # G = [F(u); <u − u_prev, wt> − ds], the Jacobian nonzeros, max|G|
            F, Jnz = self.ev(u)
            G[:-1] = F
            G[-1] = wt @ (u - u_prev) - ds
            return Jnz, _inf_norm(G)

        for it in range(1, self.max_it + 1):
            Jnz, gnorm = residual()
            if not math.isfinite(gnorm):
                return CorrectorResult(u, False, it, "residual not finite")
            if (
                it > 2
                and fresh
                and fac is not None
                and gnorm <= 100 * self.tol
                and (gnorm > 0.25 * gnorm_old or it == self.max_it)
            ):
                # Near a branch point the bordered matrix is ill-conditioned: the residual
                # stalls at rounding level while the step wanders. Accept the point.
                return CorrectorResult(
                    u, True, it - 1, "converged (residual at rounding level)", fac
                )
            halvings = 0
            while (
                du is not None
                and gnorm > 2 * gnorm_old
                and gnorm > 100 * self.tol
                and halvings < self.max_halvings
            ):
                du *= 0.5  # damping: back off along the last Newton direction
                u -= du
                Jnz, gnorm = residual()
                halvings += 1
            fresh = not (chord and it == 2 and halvings == 0)
            if fresh:
                try:
                    fac = self.bm.factor(Jnz, wt, G)
                except SingularMatrix as e:
                    return CorrectorResult(u, False, it, f"singular Newton matrix ({e})")
                du = -(fac.solve(G) if fac.presolved is None else fac.presolved)
            else:
                assert fac is not None  # a chord step follows the first iteration's factor
                du = -fac.solve(G)
            u += du
            gnorm_old = gnorm
            step = _inf_norm(du)
            if not math.isfinite(step):  # max|du| is NaN or inf if any component is
                return CorrectorResult(u, False, it, "Newton step not finite")
            # converged when this step, or the next one predicted by quadratic convergence
            # (|Δu_k|² / |Δu_{k−1}|), is below the tolerance
            if step <= self.tol * scale or (
                it > 1 and step * step <= self.tol * scale * last_step and step < 1e-3 * scale
            ):
                if not fresh and step * step > polish * self.tol * scale * last_step:
                    # polish: error ~ rate |Δu| -> rate² |Δu|, as a Newton step's
                    residual()
                    assert fac is not None  # not fresh: a chord step, after a factorisation
                    last = fac.solve(G)
                    if np.all(np.isfinite(last)):
                        u -= last
                return CorrectorResult(u, True, it, "converged", fac, exact=fresh)
            last_step = step

        return CorrectorResult(u, False, self.max_it, f"no convergence in {self.max_it} iterations")


class IpoptCorrector:
    """IPOPT (CasADi ``nlpsol``) on the square system: f = 0, equality constraints
    ``[F(u); <u − u_prev, t_prev>_W − ds] = 0``. Built once per discretisation: previous point,
    weighted tangent, step, parameters and mesh are NLP parameters; warm-started."""

    name = "ipopt"

    def __init__(
        self, tolerance: float = 1e-10, max_iterations: int = 50, options: dict | None = None
    ):
        self.tol, self.max_it = tolerance, max_iterations
        self.extra = dict(options or {})

    def setup(self, coll: Collocation, evaluator: Evaluator, bordered: BorderedSolver) -> None:
        self.ev = evaluator
        N = coll.size
        u = ca.MX.sym("u", N)
        prm = ca.MX.sym("prm", 2 * N + 1 + len(coll.param_names) + len(evaluator.mesh))
        u0, wt, ds = prm[:N], prm[N : 2 * N], prm[2 * N]
        pf = prm[2 * N + 1 : 2 * N + 1 + len(coll.param_names)]
        mesh = prm[2 * N + 1 + len(coll.param_names) :]
        g = ca.vertcat(coll.residual(u, pf, mesh), ca.dot(wt, u - u0) - ds)
        opts: dict[str, Any] = {
            "expand": True,  # SX callbacks: 1.4-2x faster corrections than the MX graph
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": self.tol,
            "ipopt.constr_viol_tol": self.tol,
            "ipopt.max_iter": self.max_it,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
        }
        opts.update(self.extra)
        nlp = {"x": u, "p": prm, "f": 0, "g": g}
        # CasADi's stubs type the NLP dict's values as SX-like only, not MX
        self.solver = ca.nlpsol("corrector", "ipopt", nlp, opts)  # type: ignore[arg-type]

    def correct(
        self, u_pred, u_prev, wt, ds, chord: bool = False, polish: float = POLISH
    ) -> CorrectorResult:
        del chord, polish  # IPOPT factorises by itself
        prm = np.concatenate([u_prev, wt, [ds], self.ev.p_fixed, self.ev.mesh])
        sol = self.solver(x0=u_pred, p=prm, lbg=0, ubg=0)
        st = self.solver.stats()
        u = np.array(sol["x"]).ravel()
        ok = bool(st["success"])
        return CorrectorResult(u, ok, int(st.get("iter_count", 0)), st["return_status"])


def _inf_norm(x: np.ndarray) -> float:
    """``max |x|`` (NaN if any entry is NaN); the ndarray method costs half of ``np.max``."""
    return float(np.abs(x).max())


def make_corrector(name: str, tolerance: float, max_iterations: int):
    if name == "newton":
        return NewtonCorrector(tolerance, max_iterations)
    if name == "ipopt":  # IPOPT's tol bounds the residual: 100x below the Newton step tolerance
        return IpoptCorrector(tolerance * 1e-2, max(max_iterations, 30))
    raise ValueError(f"solver.corrector must be 'newton' or 'ipopt', got {name!r}")
