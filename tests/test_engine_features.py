"""Integral constraints, free parameters, stop events, both switching directions."""

import math

import casadi as ca
import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq

from rodcont.bvp import BVP
from rodcont.problems import bratu, elastica


def bratu_by_mass() -> BVP:
    """Bratu with λ free and the mass ∫u ds prescribed by an integral constraint."""
    p = BVP("bratu_mass", parameters={"mass": 0.0, "lambda": 0.0}, free=["lambda"])
    p.add_segment(
        "s",
        ["u", "v"],
        lambda s, x, q: [x["v"], -q["lambda"] * ca.exp(x["u"])],
        guess=lambda s, q: np.zeros((len(s), 2)),
    )
    p.add_conditions("dirichlet", lambda a, b, q: [a["u"], b["u"]])
    p.add_integral("mass", lambda s, x, q: x["u"] - q["mass"])
    return p


def exact_mass(lam: float) -> float:
    th = brentq(lambda t: t - math.sqrt(2 * lam) * math.cosh(t / 4), 1e-12, bratu.fold_theta())
    return quad(lambda x: float(bratu.exact_solution(th, x)), 0, 1, epsabs=1e-14)[0]


def test_integral_constraint_and_free_parameter(continuer):
    cont, start = continuer(
        bratu_by_mass(),
        10,
        4,
        ["mass", "lambda"],
        ds=0.05,
        ds_max=0.1,
        max_steps=100,
        bounds={"mass": (-1, 0.5)},
        adapt_every=0,
    )
    br = cont.follow(start)
    end = br.points[-1]
    assert abs(end.params["mass"] - 0.5) < 1e-14  # located end point on the bound (2.2e-16)
    checked = 0
    for pt in br.points[2::5]:
        lam, mass = pt.params["lambda"], pt.params["mass"]
        # the constraint is the same Gauss quadrature: measured 0
        assert abs(cont.solution(pt).integral(lambda s, x, q: x["u"]) - mass) < 1e-14
        # discretisation error of 10 x 4: measured <= 5.2e-11
        assert abs(exact_mass(lam) - mass) < 5e-10
        checked += 1
    assert checked >= 3


def test_stop_event_ends_the_branch(continuer):
    from rodcont.continuation import Event

    cont, start = continuer(
        bratu.build(),
        10,
        4,
        ["lambda"],
        ds=0.1,
        ds_max=0.5,
        max_steps=100,
        events=[Event("u_max", 2.0, stop=True)],
    )
    br = cont.follow(start)
    last = br.points[-1]
    assert last.type == "UZ" and abs(last.monitors["u_max"] - 2.0) < 1e-13  # measured 8.9e-16
    assert "UZ1 reached" in br.stop_reason
    assert any(p.type == "LP" for p in br.special)  # u_max = 2 lies past the fold


def test_switch_both_directions(continuer):
    cont, start = continuer(
        elastica.build(),
        20,
        4,
        ["P", "Q"],
        ds=5,
        ds_max=5,
        max_steps=30,
        bounds={"P": (-1, 60)},
        adapt_every=0,
    )
    triv = cont.follow(start)
    bp = [p for p in triv.special if p.type == "BP"][0]
    cont.set.bounds, cont.set.max_steps = {"P": (0, 60)}, 40
    up, down = cont.switch(bp, both=True)
    y_up = up.points[-1].monitors["midpoint_deflection"]
    y_dn = down.points[-1].monitors["midpoint_deflection"]
    # mirror images: measured 5.6e-17 (|y| ~ 0.3), both ends at P = 60 exactly
    assert y_up * y_dn < 0 and abs(y_up + y_dn) < 1e-14
    assert abs(up.points[-1].params["P"] - 60) < 1e-12


def test_grow_a_problem_with_add_parameter(continuer):
    """The library path of the README: parameters added one by one, a free one included."""
    p = BVP("grown")
    p.add_parameter("lam", 0.0).add_parameter("shift", 0.0, free=True)
    p.add_segment(
        "s",
        ["u", "v"],
        lambda s, x, q: [x["v"], -q["lam"] * ca.exp(x["u"])],
        guess=lambda s, q: np.zeros((len(s), 2)),
    )
    # u(0) = shift, u(1) = 0, and u'(0) + u'(1) = 0 (symmetry) fixes shift = 0
    p.add_conditions("bc", lambda a, b, q: [a["u"] - q["shift"], b["u"], a["v"] + b["v"]])
    cont, start = continuer(p, 10, 4, ["lam", "shift"], ds=0.1, ds_max=0.5, max_steps=60)
    lp = [pt for pt in cont.follow(start).special if pt.type == "LP"][0]
    # the Bratu fold on 10 x 4 (adapted): measured 9.5e-11, shift 4.5e-15
    assert abs(lp.params["lam"] - bratu.fold_lambda()) < 1e-9
    assert abs(lp.params["shift"]) < 5e-14


def test_failure_mid_run_keeps_results_and_says_why(tmp_path):
    import json

    from rodcont.collocation import Collocation
    from rodcont.continuation import Continuer, Settings
    from rodcont.correctors import NewtonCorrector
    from rodcont.results import ResultWriter
    from rodcont.runner import initial_guess

    prob = bratu.build()
    calls = {"n": 0}

    def broken(sol):  # a monitor whose evaluation aborts the run at the 6th point
        calls["n"] += 1
        if calls["n"] > 6:
            raise KeyboardInterrupt
        return 0.0

    prob.add_monitor("fragile", broken)
    coll = Collocation(prob, 10, 4, ["lambda"])
    writer = ResultWriter(tmp_path, {"problem": "bratu", "monitors": [], "parameters": []})
    cont = Continuer(coll, NewtonCorrector(), Settings("lambda", ds=0.1), prob.parameters, writer)
    start = cont.start(initial_guess(coll, prob, cont.mesh))
    try:
        cont.follow(start)
    except KeyboardInterrupt:
        pass
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["branches"][0]["stop_reason"].startswith("interrupted: KeyboardInterrupt")
    rows = (tmp_path / "branch_1.csv").read_text().splitlines()
    assert len(rows) >= 5  # header + the points computed before the interruption


def test_blas_is_single_threaded_while_following_and_restored_after(continuer):
    """OpenBLAS threads only slow the small factorisations down (8x on a busy 2-core machine):
    follow() limits BLAS to one thread and gives the caller's setting back."""
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads():
        return [d["num_threads"] for d in threadpool_info() if d["user_api"] == "blas"]

    seen = []
    cont, start = continuer(bratu.build(), 10, 4, ["lambda"], ds=0.1, max_steps=3)
    with threadpool_limits(limits=2, user_api="blas"):  # a caller's setting other than 1
        before = blas_threads()
        cont.follow(start, progress=lambda pt: seen.extend(blas_threads()))
        after = blas_threads()
    assert seen and all(n == 1 for n in seen)
    assert after == before
