"""Clamped–clamped elastica: branch points and the buckled branch against closed forms."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from rodcont.problems import elastica

P1, P2 = elastica.branch_points()


def test_reference_formulas_are_consistent():
    assert math.isclose(P1, 4 * math.pi**2, rel_tol=1e-15)
    x1 = math.sqrt(P2) / 2
    # measured 8.9e-16 (tan x1 and x1 ~ 4.5)
    assert abs(math.tan(x1) - x1) < 1e-14 and math.pi < x1 < 1.5 * math.pi
    # elliptic reference vs direct integration of the clamped shape from its end moment
    P = 120.0
    ref = elastica.buckled_reference(P)
    sol = solve_ivp(
        lambda s, z: [z[1], -P * math.sin(z[0]), math.cos(z[0]), math.sin(z[0])],
        (0, 1),
        [0, ref["end_moment"], 0, 0],
        rtol=1e-12,
        atol=1e-13,
        dense_output=True,
    )
    th1, _, x1e, y1e = sol.y[:, -1]
    # ODE rtol 1e-12: measured 2.2e-11, 8.4e-14, 2.4e-12, 4.1e-14
    assert abs(th1) < 2e-10 and abs(y1e) < 1e-12
    assert abs((1 - x1e) - ref["end_shortening"]) < 3e-11
    assert abs(sol.sol(0.5)[3] - ref["midpoint_deflection"]) < 5e-13


@pytest.fixture(scope="module")
def run():
    from rodcont.collocation import Collocation
    from rodcont.continuation import Continuer, Settings
    from rodcont.correctors import NewtonCorrector
    from rodcont.runner import initial_guess

    prob = elastica.build()
    coll = Collocation(prob, 20, 6, ["P", "Q"])
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings("P", ds=5, ds_max=5, max_steps=100, bounds={"P": (-1, 100)}, adapt_every=0),
        prob.parameters,
    )
    trivial = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    cont.set.bounds = {"P": (0, 170)}
    cont.set.ds_max = 2.0
    bps = [p for p in trivial.special if p.type == "BP"]
    buckled = cont.switch(bps[0])[0]
    return trivial, bps, buckled


def test_two_branch_points_below_100(run):
    _, bps, _ = run
    assert len(bps) == 2
    # trivial branch exact on any mesh, so only the location: measured 6.4e-14, 1.4e-13
    assert abs(bps[0].params["P"] - P1) <= 2e-12
    assert abs(bps[1].params["P"] - P2) <= 2e-12


def test_buckled_branch_matches_elliptic_solution(run):
    _, _, buckled = run
    Ps = [p.params["P"] for p in buckled.points]
    assert max(Ps) > 160
    checked = 0
    # discretisation error of 20 x 6 (estimates <= 1e-5, mesh values superconvergent):
    # measured 6.1e-10, 3.0e-10, 8.1e-9 (end moment ~ 2 sqrt(P) ~ 25)
    tol = {"end_shortening": 6e-9, "midpoint_deflection": 3e-9, "end_moment": 8e-8}
    for p in buckled.points[1:]:
        if p.params["P"] < P1 + 1.0:
            continue
        ref = elastica.buckled_reference(p.params["P"])
        for k, t in tol.items():
            assert abs(abs(p.monitors[k]) - ref[k]) <= t, (p.params, k)
        if p.type != "BP":  # at the secondary branch point Q is undetermined to first order
            assert abs(p.params["Q"]) < 1e-10  # symmetric mode: no lateral reaction (9.6e-12)
        checked += 1
    assert checked > 40


def test_secondary_branch_point_on_buckled_branch(run):
    # Where the ends meet (Δ = 1) the symmetric branch has an asymmetric branch point; AUTO
    # with NCOL = 2 sees it only as a spurious fold near P = 86.
    _, _, buckled = run
    bp = [p for p in buckled.special if p.type == "BP"]
    assert len(bp) == 1
    # the exact P where the ends meet, from the elliptic closed form (2 - 2E/K = 1)
    P_meet = brentq(
        lambda P: elastica.buckled_reference(P)["end_shortening"] - 1.0, 85.0, 88.0, xtol=1e-13
    )
    # measured 8.4e-12 (P = 86.196) and 2.7e-13 in the end shortening
    assert abs(bp[0].params["P"] - P_meet) < 1e-10
    assert abs(bp[0].monitors["end_shortening"] - 1.0) < 3e-12
    assert np.all(np.diff([p.params["P"] for p in buckled.points]) > 0)  # no spurious fold


def test_correctors_agree(continuer):
    found = {}
    for corr in ("newton", "ipopt"):
        cont, start = continuer(
            elastica.build(),
            10,
            4,
            ["P", "Q"],
            corrector=corr,
            ds=5,
            ds_max=5,
            max_steps=30,
            bounds={"P": (-1, 90)},
            adapt_every=0,
        )
        br = cont.follow(start)
        found[corr] = [p.params["P"] for p in br.special if p.type == "BP"]
    assert len(found["newton"]) == len(found["ipopt"]) == 2
    # P ~ 40-80; measured difference 0 (the trivial branch is exact: both correctors
    # converge to u = 0 and the located P is the same): 1e-12 is ~1e-14 relative
    np.testing.assert_allclose(found["newton"], found["ipopt"], rtol=0, atol=1e-12)


@pytest.mark.parametrize("ntst,adapt", [(10, 0), (20, 0), (10, 3), (20, 3)])
def test_ncol2_coarse_mesh_does_not_drift_silently(continuer, caplog, ntst, adapt):
    # AUTO-07p with NCOL = 2, NTST <= 20: the symmetric branch drifts off symmetry, meets a
    # spurious fold near P = 86 and never reaches P = 100, without warning.
    # 50 steps: the switched branch's first step is its ds_max = 2 (it took ds = 5 before)
    cont, start = continuer(
        elastica.build(),
        ntst,
        2,
        ["P", "Q"],
        ds=5,
        ds_max=5,
        max_steps=50,
        bounds={"P": (-1, 100)},
        adapt_every=adapt,
    )
    with caplog.at_level("WARNING"):
        triv = cont.follow(start)
        bp1 = [p for p in triv.special if p.type == "BP"][0]
        cont.set.bounds, cont.set.ds_max = {"P": (0, 120)}, 2.0
        buck = cont.switch(bp1)[0]
    assert any("error estimate" in r.message for r in caplog.records)  # the user is told
    assert max(p.params["P"] for p in buck.points) >= 120 - 1e-9
    assert not [p for p in buck.special if p.type == "LP"]
    if adapt == 0:  # symmetric mesh: symmetric collocation keeps Q = 0 exactly
        # measured 3.7e-12 (10 intervals), 2.0e-12 (20): Newton's residual
        assert max(abs(p.params["Q"]) for p in buck.points if p.type != "BP") < 4e-11
