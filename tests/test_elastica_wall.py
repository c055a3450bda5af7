"""Elastica below a wall: each contact structure's BVP, continued in P by the engine from a
reference guess (NTST 20 x NCOL 6), against the closed forms of elastica_wall_reference."""

import math

import numpy as np
import pytest

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Event, Settings
from rodcont.correctors import NewtonCorrector
from rodcont.problems import elastica_wall as W
from rodcont.problems import elastica_wall_reference as R
from rodcont.runner import initial_guess

H = 0.1
TOL = 1e-8  # acceptance; measured errors are stated per test


def _run(structure, P0, event, ds=2.0, max_steps=60, seed=None):
    prob = W.build(structure, H)
    if seed is None:
        W.seed_from_reference(prob, P0)
    else:
        W.seed(prob, *seed)
    coll = Collocation(prob, 20, 6, ["P"] + prob.free)
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings(
            "P",
            ds=ds,
            ds_max=10.0,
            max_steps=max_steps,
            bounds={"P": (0.0, 400.0)},
            events=[event],
            adapt_every=0,
        ),
        prob.parameters,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    return cont, br


def _lateral_force(structure, seg, p):
    if structure == "free":
        return p["Q"]
    if structure == "point":
        return p["Q"] if seg == "left" else p["Q"] - p["N"]
    return {"left": p["N1"], "flat": 0.0, "right": -p["N2"]}[seg]


def _hamiltonian_spread(cont, pt, structure):
    """Largest variation of H over the nodes of any segment, relative to P (H ~ −P);
    measured <= 8e-12 on every structure (stage values carry the interior error)."""
    sol = cont.solution(pt)
    worst = 0.0
    for seg in (s.name for s in cont.coll.bvp.segments):
        H_ = R.hamiltonian(
            sol.nodes("theta", seg),
            sol.nodes("m", seg),
            pt.params["P"],
            _lateral_force(structure, seg, pt.params),
        )
        worst = max(worst, float(np.ptp(H_)) / pt.params["P"])
    return worst


def test_free_structure_reaches_the_wall():
    cont, br = _run("free", 39.6, Event("wall_gap", 0.0, True, "CE"))
    ce = [p for p in br.special if p.type == "CE"]
    assert len(ce) == 1
    touch = R.touch(H)
    # measured: P 5e-14, shortening 6e-15
    assert abs(ce[0].params["P"] - touch["P"]) <= TOL
    assert abs(ce[0].monitors["end_shortening"] - touch["end_shortening"]) <= TOL
    for p in br.points:
        ref = R.free(p.params["P"], H)
        for k in ("end_shortening", "end_moment", "wall_gap"):
            assert abs(p.monitors[k] - ref[k]) <= TOL, (p.params["P"], k)
        assert _hamiltonian_spread(cont, p, "free") < 1e-10


def test_point_structure_to_line_contact_start():
    cont, br = _run("point", 60.0, Event("contact_moment", 0.0, True, "LC"), ds=4.0)
    lc = [p for p in br.special if p.type == "LC"]
    assert len(lc) == 1
    ref_lc = R.line_contact_start(H)
    # measured: P 8e-14, N 3e-14, shortening 7e-15 (with the θ-form conditions the
    # Jacobian is singular at LC and P was 1.4e-5 off)
    assert abs(lc[0].params["P"] - ref_lc["P"]) <= TOL
    assert abs(lc[0].params["N"] - ref_lc["N"]) <= TOL
    assert abs(lc[0].monitors["end_shortening"] - ref_lc["end_shortening"]) <= TOL
    assert len(br.points) > 10
    for p in br.points:
        ref = R.point(p.params["P"], H)
        # measured worst (P = 150): N 1.4e-9, moments 3.8e-10, shortening 1e-11
        for k in ("end_shortening", "end_moment", "contact_moment"):
            assert abs(p.monitors[k] - ref[k]) <= TOL, (p.params["P"], k)
        assert abs(p.params["N"] - ref["N"]) <= 1e-8 * max(1.0, ref["N"] / 10)
        assert p.params["N"] >= 0
        assert abs(p.params["sc"] - 0.5) < 1e-12
        # the angles implied by the first integral: the contact is tangent, the end clamped
        assert abs(p.monitors["contact_angle"]) < 1e-9 and abs(p.monitors["clamp_angle"]) < 1e-9
        assert _hamiltonian_spread(cont, p, "point") < 1e-10


def test_line_structure_to_lift_off():
    cont, br = _run("line", 160.0, Event("flat_buckling", 0.0, True, "FL"), ds=4.0)
    fl = [p for p in br.special if p.type == "FL"]
    assert len(fl) == 1
    ref_fl = R.lift_off(H)
    # measured: P 1.7e-13
    assert abs(fl[0].params["P"] - ref_fl["P"]) <= TOL
    assert abs(fl[0].params["l"] - ref_fl["flat_length"]) <= TOL
    assert len(br.points) > 10
    for p in br.points:
        ref = R.line(p.params["P"], H)
        # measured worst: edge forces 3.4e-9 = 3.4e-11 relative, lengths 4e-12, shortening 1e-13
        assert abs(p.monitors["end_shortening"] - ref["end_shortening"]) <= TOL
        assert abs(p.params["l"] - ref["flat_length"]) <= TOL
        assert abs(p.params["a"] - ref["free_length"]) <= TOL
        for n in ("N1", "N2"):
            assert abs(p.params[n] - ref["N"]) <= 3e-10 * ref["N"], (p.params["P"], n)
            assert p.params[n] > 0
        for k in ("edge_angle", "clamp_angle", "flat_height", "end_moment"):
            assert abs(p.monitors[k]) < 1e-9, k
        assert _hamiltonian_spread(cont, p, "line") < 1e-10


def test_line_structure_starts_with_no_flat_part():
    # what a rebuild at LC hands over: l = 0, each edge half the point force
    lc = R.shoot_line_contact_start(H)
    seed = (lc.state, {"P": lc.P, "N1": lc.values["Q"], "N2": lc.values["Q"], "a": 0.5, "l": 0.0})
    cont, br = _run("line", None, Event("P", 170.0, True, "UZ"), ds=1.0, seed=seed)
    assert abs(br.points[0].params["l"]) < 1e-12
    assert br.points[-1].params["P"] == pytest.approx(170.0, abs=1e-9)
    for p in br.points[1:]:
        ref = R.line(p.params["P"], H)
        assert p.params["l"] > 0
        assert abs(p.params["l"] - ref["flat_length"]) <= TOL  # measured 2e-12
        assert abs(math.fsum([p.params["N1"], -ref["N"]])) <= 1e-10 * ref["N"]


def _continue(prob, events, ds, bounds=(0.0, 400.0)):
    coll = Collocation(prob, 20, 6, ["P"] + prob.free)
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings(
            "P",
            ds=ds,
            ds_max=10.0,
            max_steps=80,
            bounds={"P": bounds},
            events=events,
            adapt_every=0,
        ),
        prob.parameters,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    return cont, br


def test_route_by_rebuilds_from_engine_solutions():
    # the scene's route with each structure started from the previous one's located event
    # (no reference guess after the first): free -> CE -> point -> LC -> line -> FL
    cont, br = _run("free", 39.6, Event("wall_gap", 0.0, True, "CE"))
    ce = br.special[-1]
    cont, br = _continue(
        W.rebuild(cont.solution(ce), "point"), [Event("contact_moment", 0.0, True, "LC")], ds=4.0
    )
    assert br.points[1].params["N"] > 0  # continued into the wall, not away from it
    lc = br.special[-1]
    assert lc.type == "LC"
    cont, br = _continue(
        W.rebuild(cont.solution(lc), "line"), [Event("flat_buckling", 0.0, True, "FL")], ds=4.0
    )
    fl = br.special[-1]
    assert fl.type == "FL"
    # measured: CE 5e-14, LC 6e-13, FL 4.5e-13, shortenings <= 1e-14 (with the bare factor
    # m(0) + m(sc) = 0 the point BVP is singular at the touch and this start failed)
    assert abs(ce.params["P"] - R.touch(H)["P"]) <= TOL
    assert abs(lc.params["P"] - R.line_contact_start(H)["P"]) <= TOL
    assert abs(lc.monitors["end_shortening"] - R.line_contact_start(H)["end_shortening"]) <= TOL
    assert abs(fl.params["P"] - R.lift_off(H)["P"]) <= TOL
    assert abs(fl.monitors["end_shortening"] - R.lift_off(H)["end_shortening"]) <= TOL


def test_free_structure_from_the_trivial_branch():
    # trivial branch -> BP -> both buckled directions: the one bulging up touches the wall
    # (CE), the other never does (wall_gap stays h)
    prob = W.build("free", H)
    coll = Collocation(prob, 20, 6, ["P", "Q"])
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings(
            "P",
            ds=5.0,
            ds_max=5.0,
            max_steps=40,
            bounds={"P": (-1.0, 60.0)},
            events=[Event("wall_gap", 0.0, True, "CE")],
            adapt_every=0,
        ),
        prob.parameters,
    )
    trivial = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    assert all(p.monitors["wall_gap"] == pytest.approx(H, abs=1e-14) for p in trivial.points)
    bp = [p for p in trivial.special if p.type == "BP"][0]
    cont.set.ds, cont.set.ds_max = 0.1, 0.5
    up, down = sorted(cont.switch(bp, both=True), key=lambda b: b.points[-1].monitors["wall_gap"])
    ce = [p for p in up.special if p.type == "CE"]
    assert len(ce) == 1
    assert abs(ce[0].params["P"] - R.touch(H)["P"]) <= TOL  # measured 4e-14
    assert not [p for p in down.special if p.type == "CE"]
    assert min(p.monitors["wall_gap"] for p in down.points) == pytest.approx(H, abs=1e-12)


def _two(P0, seed_params, state, bounds, ds, chord=True):
    prob = W.seed(W.build("two", H), state, {"P": P0} | seed_params)
    coll = Collocation(prob, 20, 6, ["P"] + prob.free)
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings("P", ds=ds, ds_max=5.0, max_steps=40, bounds=bounds, adapt_every=0, chord=chord),
        prob.parameters,
    )
    return cont, cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))


def _line_in_two_contact_structure(chord=True):
    shot = R.shoot_line(300.0, H)
    v = shot.values
    return _two(
        300.0,
        {
            "NA": v["N"],
            "NB": v["edge_force_right"],
            "Qm": 0.0,
            "a": v["free_length"],
            "lm": v["flat_length"],
        },
        shot.state,
        {"P": (0.0, 360.0)},
        4.0,
        chord=chord,
    )


def test_two_contact_structure_has_the_lift_off_as_branch_point():
    # the line contact (flat arch) solves the two-contact BVP; the lifted branch crosses it
    # at FL, seen by the determinant test
    cont, br = _line_in_two_contact_structure()
    bps = [p for p in br.special if p.type == "BP"]
    assert len(bps) == 1
    # measured 2.3e-8 here (4.4e-8 with ds = 2; 1.4e-4 with chord=False): the location is
    # poor at this branch point, whose two branches meet at a small angle (dP/dk_m = -890)
    assert abs(bps[0].params["P"] - R.lift_off(H)["P"]) <= 1e-6
    for p in br.points:
        ref = R.line(p.params["P"], H)
        assert abs(p.params["lm"] - ref["flat_length"]) <= TOL  # measured 3e-12
        assert abs(p.monitors["sag"]) < 1e-12


def test_switch_at_lift_off_reaches_the_lifted_branch():
    # full Newton: the located BP is 1.4e-4 off in P (see above) but the switched branches
    # are exact: one is the line contact continued (flat), the other the lifted branch.
    # Sensitive: after following the line contact to P = 400 with chord steps and
    # ds_max = 10, both switched branches stayed flat (the branches meet at a small angle)
    cont, br = _line_in_two_contact_structure(chord=False)
    bp = [p for p in br.special if p.type == "BP"][0]
    cont.set.bounds = {"P": (300.0, 400.0)}
    cont.set.max_steps = 8
    flat, lifted = sorted(
        cont.switch(bp, both=True), key=lambda b: max(p.monitors["sag"] for p in b.points)
    )
    assert max(p.monitors["sag"] for p in flat.points) < 1e-12
    assert all(p.params["P"] < R.lift_off(H)["P"] for p in lifted.points[1:])
    for p in lifted.points[1:]:
        k_m = -p.monitors["contact_moment"] / (2 * math.sqrt(p.params["P"]))
        assert abs(p.params["P"] - R.lifted(k_m, H)["P"]) <= TOL  # measured 3.3e-10
        assert p.monitors["sag"] > 0 and p.params["NA"] > 0


def test_two_contact_structure_follows_the_lifted_branch():
    # from the closed form at k_m = 0.05 towards the lift-off: P and the contact force
    # against the closed form at the arch modulus read from the contact moment
    c = R.lifted(0.05, H)
    a = c["contact_position"]
    shot = R.shoot_two_contacts(
        c["P"], H, guess=[c["end_moment"], c["N"], a, 0.0, 1 - 2 * a, -c["N"]]
    )
    v = shot.values
    # full Newton: chord-step points are ~1e-7 off here (ill-conditioned near FL)
    cont, br = _two(
        c["P"],
        {"NA": v["N"], "NB": v["N_right"], "Qm": v["Q_middle"], "a": a, "lm": 1 - 2 * a},
        shot.state,
        {"P": (250.0, 400.0), "sag": (1e-3, 1.0)},
        2.0,
        chord=False,
    )
    assert br.points[-1].monitors["sag"] == pytest.approx(1e-3, abs=1e-12)
    Ps = [p.params["P"] for p in br.points]
    assert np.all(np.diff(Ps) > 0) and Ps[-1] < R.lift_off(H)["P"]  # subcritical
    for p in br.points:
        k_m = -p.monitors["contact_moment"] / (2 * math.sqrt(p.params["P"]))
        ref = R.lifted(k_m, H)
        # measured: P 5.7e-10, N 2.9e-10, shortening 3e-14 (worst, nearest to FL)
        assert abs(p.params["P"] - ref["P"]) <= TOL
        assert abs(p.params["NA"] - ref["N"]) <= TOL
        assert abs(p.monitors["end_shortening"] - ref["end_shortening"]) <= TOL
        assert p.params["NA"] > 0 and p.params["NB"] > 0 and abs(p.params["Qm"]) < 1e-10
        assert p.monitors["sag"] > 0
