"""Rod scenes: effects and unknowns, straight solution, first branch point vs linear stability."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import make_corrector
from rodcont.rod import scenes
from rodcont.rod.model import HALF_STATES, PLANAR_STATES, STATES
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess


def straight_continuer(
    prob, n0: float, dn: float, ntst: int = 10, ncol: int = 4, tol: float = 1e-10, **kw
):
    """Continuer on the straight branch from ``n0`` with steps of about ``dn`` turns."""
    prob.parameters["turns"] = n0
    K3 = prob.parameters["K3"]
    ds = dn * math.sqrt((2 * math.pi * K3) ** 2 + 2.0)  # |du/dn| in the arclength norm
    coll = Collocation(prob, ntst, ncol, ["turns"] + prob.free)
    st = Settings("turns", ds=ds, ds_max=ds, **kw)
    cont = Continuer(coll, make_corrector("newton", tol, 8), st, prob.parameters)
    return cont, cont.start(initial_guess(coll, prob, cont.mesh))


# -- effects: a scene carries only the unknowns of what it asks for ----------------------------
def test_scene_unknowns_follow_effects():
    planar = scenes.planar_elastica()
    assert [s.states for s in planar.segments] == [list(PLANAR_STATES)]
    assert not any(n.startswith("q") for n in planar.segments[0].states)
    assert set(planar.parameters) == {"P", "Q"}

    half = scenes.twisted_rod()
    assert half.name == "twisted_rod_half" and len(half.segments) == 1
    assert half.segments[0].states == list(HALF_STATES)  # the centreline is not collocated
    assert not {"x", "y", "z"} & set(half.segments[0].states)
    assert set(half.parameters) == {"turns", "tension", "K3", "force_x", "force_y"}
    assert "K2" not in half.parameters

    full_iso = scenes.twisted_rod(rod={"formulation": "full"})
    assert [s.name for s in full_iso.segments] == ["left", "right"]
    assert "K2" not in full_iso.parameters and "phase_force" in full_iso.free

    aniso = scenes.twisted_rod(rod={"bending_stiffness_2": 1.02})
    assert aniso.name == "twisted_rod_full_anisotropic" and len(aniso.segments) == 1
    assert aniso.parameters["K2"] == pytest.approx(1.02, rel=1e-15, abs=0)  # measured 0
    assert "phase_force" not in aniso.parameters
    for prob in (full_iso, aniso):  # no formulation collocates the centreline
        assert all(seg.states == list(STATES) for seg in prob.segments)
    # its conditions are integrals of the tangent, and there are no other integrals
    assert [i.name for i in half.integrals] == ["midpoint_on_axis"]
    assert [i.name for i in full_iso.integrals] == ["phase", "end_x", "end_y"]
    assert [i.name for i in aniso.integrals] == ["end_x", "end_y"]
    assert planar.integrals == []
    for prob in (planar, half, full_iso, aniso):  # no contact effect exists yet
        names = list(prob.parameters) + [s for seg in prob.segments for s in seg.states]
        assert not any("contact" in n for n in names)


def test_impossible_scene_values_name_their_key():
    with pytest.raises(ValueError, match="rod.formulation"):
        scenes.twisted_rod(rod={"bending_stiffness_2": 1.1, "formulation": "half"})
    with pytest.raises(ValueError, match="rod.bending_stiffness_2"):
        scenes.twisted_rod(rod={"bending_stiffness_2": -1.0})
    with pytest.raises(ValueError, match="rod.formulation"):
        scenes.twisted_rod(rod={"formulation": "quarter"})
    with pytest.raises(ValueError, match="rod.twist_stiffness"):
        scenes.planar_elastica(rod={"twist_stiffness": 1.0})
    with pytest.raises(ValueError, match="units.kT_pN_nm"):
        scenes.twisted_rod(
            rod={"length": 1000.0},
            load={"tension": 1.0},
            units={"system": "physical", "persistence_length_nm": 50.0},
        )
    with pytest.raises(ValueError, match="rod.length"):
        scenes.twisted_rod(load={"tension": 1.0}, units={"system": "physical"})


def test_scaling_to_unit_stiffness_and_length():
    prob = scenes.twisted_rod(
        rod={"length": 2.0, "bending_stiffness": 4.0, "twist_stiffness": 6.0}, load={"tension": 3.0}
    )
    # f L²/K0 and K3/K0: measured 0 (the default rel=1e-6 would hide a wrong scaling digit)
    assert prob.parameters["tension"] == pytest.approx(3.0 * 4 / 4.0, rel=1e-15, abs=0)
    assert prob.parameters["K3"] == pytest.approx(1.5, rel=1e-15, abs=0)
    names = [m.name for m in prob.monitors]
    assert "end_to_end_user" in names and "torque_user" in names


@pytest.mark.parametrize("formulation", ["half", "full"])
def test_straight_rod_is_a_solution_with_exact_invariants(formulation):
    prob = scenes.twisted_rod(rod={"formulation": formulation}, load={"tension": 10.0}, turns=0.37)
    cont, pt = straight_continuer(prob, 0.37, 0.05)
    tau = 2 * np.pi * 0.37
    m = pt.monitors
    # exact on any mesh: rounding only. Measured (half, full): extension 2.2e-15, 3.1e-15;
    # torque (~3.5) 1.4e-14, 2.5e-14; twist and link defect 7.8e-16, 1.6e-15; energy 1.5e-14,
    # 9.5e-15 and H 2.4e-15, 4.2e-15 relative; |q| - 1 1.2e-13; writhe and forces 0
    assert m["extension"] == pytest.approx(1.0, rel=0, abs=3e-14)
    assert m["torque"] == pytest.approx(1.5 * tau, rel=0, abs=3e-13)
    assert m["twist"] == pytest.approx(0.37, rel=0, abs=2e-14)
    assert abs(m["writhe"]) < 1e-14 and m["fuller_valid"] == 1.0
    assert abs(m["link_defect"]) < 2e-14
    assert m["energy"] == pytest.approx(0.5 * 1.5 * tau**2, rel=2e-13, abs=0)
    assert m["hamiltonian"] == pytest.approx(0.5 * 1.5 * tau**2 + 10.0, rel=5e-14, abs=0)
    assert m["quat_norm_error"] < 1e-12
    assert math.isnan(m["mirror_distance"])  # no neck on a straight rod
    for k in ("force_x", "force_y") + (("phase_force",) if formulation == "full" else ()):
        assert abs(pt.params[k]) < 1e-14


# -- the first branch point against the linear stability condition ------------------------------
# (f L²/K0, K3/K0, NTST, NCOL): the modes crowd near M = 2 sqrt(K0 f) on long rods (at f = 1000 the
# next symmetric branch point is only 0.1 turn further), so the steps are 0.01 turn there; with
# K3 = 0.5 the frame turns 20 times: the mesh must resolve the quaternion (error estimate).
# The last entry is the tolerance: ~10x the measured |n_BP - n_c| (1.6e-12, 9.2e-12, 1.4e-10,
# 8.0e-9, 1.4e-8, 4.2e-8, 1.9e-12 in this order), capped at the documented 1e-7.
CASES = [
    (0.0, 1.5, 10, 4, 2e-11),
    (10.0, 1.5, 10, 4, 1e-10),
    (10.0, 0.7, 10, 4, 1.5e-9),
    (100.0, 1.0, 10, 4, 8e-8),
    (250.0, 2.5, 10, 4, 1e-7),
    (1000.0, 1.5, 20, 4, 1e-7),
    (1000.0, 0.5, 40, 6, 2e-11),
]


@pytest.mark.parametrize("F,K3,ntst,ncol,tol", CASES)
def test_first_branch_point_matches_linear_stability(F, K3, ntst, ncol, tol):
    nc = critical_turns(F, 1.0, K3, 1.0)
    prob = scenes.twisted_rod(rod={"twist_stiffness": K3}, load={"tension": F})
    cont, start = straight_continuer(
        prob,
        nc - 0.1,
        0.01,
        ntst=ntst,
        ncol=ncol,
        tol=1e-10,
        max_steps=40,
        bounds={"turns": (0.0, nc + 0.05)},
    )
    br = cont.follow(start)
    bps = [p for p in br.special if p.type == "BP"]
    assert len(bps) == 1
    # The location error is set by the Newton tolerance (relative, times 1 + max|u| ~ M): a
    # residual left along the near-null direction shifts the zero of the determinant, hence
    # tol = 1e-10 here (measured 4.2e-8 at f = 1000, 20 × 4). The mesh only matters when it
    # does not resolve the frame's turns (K3 = 0.5 case).
    assert abs(bps[0].params["turns"] - nc) <= tol


def test_planar_elastica_scene_reproduces_the_core_branch_points():
    from rodcont.problems import elastica

    prob = scenes.planar_elastica()
    coll = Collocation(prob, 20, 6, ["P", "Q"])
    st = Settings("P", ds=5.0, ds_max=5.0, max_steps=40, bounds={"P": (-1.0, 100.0)}, adapt_every=0)
    cont = Continuer(coll, make_corrector("newton", 1e-10, 8), st, prob.parameters)
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    bps = [p.params["P"] for p in br.special if p.type == "BP"]
    # 20 x 6 mesh: measured 9.9e-14 (P ~ 40-80, discretisation and location): 1e-11
    np.testing.assert_allclose(bps, elastica.branch_points(), rtol=0, atol=1e-11)


def test_branch_switching_side_does_not_depend_on_the_mesh():
    """The kernel vector's sign comes from inverse iteration from a fixed random vector: the
    side of the pitchfork followed flipped between NTST = 12 and 16 (and 20 and 24, and on the
    anisotropic rod) before its largest free-parameter component was made positive."""
    from rodcont.bifurcation import switching_directions

    sides = []
    for ntst in (12, 16):
        prob = scenes.twisted_rod(
            rod={"twist_stiffness": 1.5},
            load={"tension": 10.0},
            turns=critical_turns(10.0, 1.0, 1.5, 1.0) - 0.05,
        )
        coll = Collocation(prob, ntst, 4, ["turns"] + prob.free)
        nc = critical_turns(10.0, 1.0, 1.5, 1.0)
        cont = Continuer(
            coll,
            make_corrector("newton", 1e-10, 8),
            Settings("turns", ds=0.05, ds_max=0.1, max_steps=20, bounds={"turns": (-1, nc + 0.03)}),
            prob.parameters,
        )
        br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
        bp = [p for p in br.special if p.type == "BP"][0]
        (d,) = switching_directions(cont, bp)
        forces = d[coll.n_states_total + 1 :]  # force_x, force_y
        assert forces[np.argmax(np.abs(forces))] > 0
        sides.append(np.sign(forces))
    assert np.array_equal(sides[0], sides[1])
