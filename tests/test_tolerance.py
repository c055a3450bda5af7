"""Tightening the tolerance never makes a result worse (issue 15.2).

* The pinned–pinned elastica with a free lateral reaction has a secondary branch point where
  its ends meet. Trial points of the location come within ~1e-9 of it, where the system is
  conditioned like 1e9: the corrector accepted points there whose state was off by 1e-6, and
  more so at the tighter tolerance. The point is now interpolated from four points at a safe
  distance (``bifurcation._zero_from_nodes``).
* The accepted points' error against the closed form of Bratu's problem, on a mesh whose
  discretisation error is far below the tolerances.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from rodcont.bvp import BVP
from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import NewtonCorrector
from rodcont.problems import bratu
from rodcont.rod.model import PLANAR_STATES, planar_rhs
from rodcont.runner import initial_guess


def pinned_elastica() -> BVP:
    p = BVP("pinned", parameters={"P": 0.0, "Q": 0.0}, free=["Q"])
    p.add_segment(
        "rod",
        list(PLANAR_STATES),
        planar_rhs,
        length=1.0,
        guess=lambda s, q: np.column_stack([0 * s, 0 * s, s, 0 * s]),
    )
    p.add_conditions("pinned", lambda a, b, q: [a["m"], a["x"], a["y"], b["m"], b["y"]])
    return p


def ends_meet():
    """Pinned elastica: √P = 2K(k), x(1) = 2E/K − 1, the ends meet where E(k) = K(k)/2."""
    m = brentq(lambda m: 2 * ellipe(m) - ellipk(m), 0.5, 0.99, xtol=1e-16, rtol=1e-15)
    return 4 * ellipk(m) ** 2


def _secondary_bp(tol: float, chord: bool, ntst: int = 20, ncol: int = 6):
    prob = pinned_elastica()
    coll = Collocation(prob, ntst, ncol, ["P", "Q"])
    cont = Continuer(
        coll,
        NewtonCorrector(tol, 8),
        Settings(
            "P", ds=1, ds_max=1, max_steps=30, bounds={"P": (-1, 12)}, adapt_every=0, chord=chord
        ),
        prob.parameters,
    )
    trivial = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    first = [p for p in trivial.special if p.type == "BP"][0]
    cont.set.bounds, cont.set.ds_max = {"P": (0, 25)}, 0.5
    buckled = cont.switch(first)[0]
    bps = [p for p in buckled.special if p.type == "BP"]
    assert len(bps) == 1, [p.label for p in buckled.special]
    return bps[0]


def test_ends_meet_reference():
    P = ends_meet()
    assert abs(P - 21.549087443518) < 1e-11
    # the same from shooting: θ(0) = 2 arcsin k, m(0) = 0 gives x(1) = 0 at this load
    from scipy.integrate import solve_ivp

    k = math.sqrt(brentq(lambda m: 4 * ellipk(m) ** 2 - P, 0.5, 0.99, xtol=1e-16))
    sol = solve_ivp(
        lambda s, z: [z[1], -P * math.sin(z[0]), math.cos(z[0])],
        (0, 1),
        [2 * math.asin(k), 0, 0],
        rtol=1e-12,
        atol=1e-13,
    )
    assert abs(sol.y[2, -1]) < 1e-9 and abs(sol.y[1, -1]) < 1e-9


@pytest.mark.parametrize("chord", [True, False])
def test_tighter_tolerance_locates_the_secondary_bp_no_worse(chord):
    P_ref = ends_meet()
    for tol in (1e-8, 1e-10):
        bp = _secondary_bp(tol, chord)
        # before: −4e-11 at 1e-8, −1.4e-8 at 1e-10; measured now ≤ 2e-13
        assert abs(bp.params["P"] - P_ref) < 2e-12, tol
        # the state too: on the buckled branch P = 4K(k)², k = sin(θ(0)/2) (before: 1.8e-6);
        # measured ≤ 1.5e-10 (d(4K²)/dk ≈ 80 amplifies the 1e-12 state error)
        k = math.sin(bp.u[0] / 2)
        assert abs(bp.params["P"] - 4 * ellipk(k * k) ** 2) < 1.5e-9, tol


def _bratu_point_errors(tol: float, chord: bool) -> float:
    prob = bratu.build()
    coll = Collocation(prob, 40, 7, ["lambda"])  # discretisation error ~1e-15 on this stretch
    cont = Continuer(
        coll,
        NewtonCorrector(tol, 12),
        Settings("lambda", ds=0.1, ds_max=0.5, max_steps=25, adapt_every=0, chord=chord),
        prob.parameters,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    worst = 0.0
    for p in br.points[1:]:
        sol = cont.solution(p)
        v0 = sol.start("v")  # u'(0) = θ tanh(θ/4) fixes the exact solution's θ
        th = brentq(lambda t, v0=v0: t * np.tanh(t / 4) - v0, 1e-12, 50, xtol=1e-15, rtol=1e-15)
        sig, X = sol.sample_segment(0)
        err = max(
            abs(p.params["lambda"] - bratu.lambda_of_theta(th)),
            np.abs(X[:, 0] - bratu.exact_solution(th, sig)).max(),
        )
        worst = max(worst, err / (1 + np.abs(X[:, 0]).max()))
    return worst


@pytest.mark.parametrize("chord", [True, False])
def test_accepted_points_error_below_tolerance(chord):
    # measured worst error / tol: Newton 1.2e-2 (tol 1e-6), chord 6.0e-2 (tol 1e-6), at
    # λ ≈ 3.46 near the fold where the convergence constant is large
    for tol in (1e-4, 1e-6, 1e-8):
        assert _bratu_point_errors(tol, chord) <= 0.6 * tol, tol


def test_failed_interpolation_nodes_fall_back_to_trials(monkeypatch, caplog):
    from rodcont import bifurcation

    monkeypatch.setattr(bifurcation, "_zero_from_nodes", lambda *a, **k: None)
    with caplog.at_level("WARNING"):
        bp = _secondary_bp(1e-8, chord=False)
    assert any("interpolation nodes failed" in r.message for r in caplog.records)
    # trials to the full tolerance near the singular point (measured 8.1e-11), not the
    # 3e-4-of-a-step search that precedes the nodes
    assert abs(bp.params["P"] - ends_meet()) < 1e-9


def test_switch_first_step_below_ds_min_is_refused():
    from rodcont.continuation import SwitchSettings
    from rodcont.problems import elastica

    prob = elastica.build()
    coll = Collocation(prob, 10, 4, ["P", "Q"])
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings("P", ds=5, ds_max=5, max_steps=20, bounds={"P": (-1, 50)}),
        prob.parameters,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    bp = [p for p in br.special if p.type == "BP"][0]
    with pytest.raises(ValueError, match="below ds_min"):
        cont.switch(bp, settings=SwitchSettings(ds_max=1e-9))
