"""The buckled branch of the clamped twisted rod: invariants, linking, half vs full rod."""

from __future__ import annotations

import numpy as np
import pytest

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Event, Settings
from rodcont.correctors import make_corrector
from rodcont.rod import monitors, scenes
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess

F, K3 = 10.0, 1.5
NC = critical_turns(F, 1.0, K3, 1.0)


def buckled_run(formulation: str, ntst: int, ncol: int):
    """Straight branch from just below the BP, switch, buckled branch to self-contact."""
    prob = scenes.twisted_rod(
        rod={"formulation": formulation, "twist_stiffness": K3}, load={"tension": F}, turns=NC - 0.1
    )
    coll = Collocation(prob, ntst, ncol, ["turns"] + prob.free)
    st = Settings("turns", ds=0.1, ds_max=0.5, max_steps=80, bounds={"turns": (-1, NC + 0.05)})
    cont = Continuer(coll, make_corrector("newton", 1e-10, 8), st, prob.parameters)
    straight = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    bp = [p for p in straight.special if p.type == "BP"]
    cont.set.bounds = {"turns": (-5.0, 20.0)}
    cont.set.max_steps = 400
    cont.set.events = [Event("mirror_distance", 0.0, stop=True)]
    buckled = cont.switch(bp[0])[0]
    return prob, cont, bp, buckled


@pytest.fixture(scope="module")
def half():
    return buckled_run("half", 30, 5)


@pytest.fixture(scope="module")
def full():
    return buckled_run("full", 20, 4)


def _special(br, kind):
    return [p for p in br.special if p.type == kind]


def test_buckled_branch_has_two_folds_and_ends_at_self_contact(half):
    prob, cont, bp, br = half
    # the straight rod is exact on any mesh: only the location error; measured 2.2e-16 here,
    # 3.5e-14 on the full rod
    assert len(bp) == 1 and abs(bp[0].params["turns"] - NC) < 1e-12
    lps = _special(br, "LP")
    assert len(lps) == 2  # subcritical: back to n < n_c, then forward again
    assert lps[0].params["turns"] > NC > lps[1].params["turns"]
    uz = _special(br, "UZ")
    assert len(uz) == 1 and br.stop_reason.startswith("UZ1 reached (event ")
    m = uz[0].monitors
    # the rod passes through itself at the planar figure-eight: n = 1, no torque, no twist
    # measured <= 2.2e-16, 1.2e-15, 1.2e-16 (the event is located to its noise level; the
    # full rod, not asserted here: 2.4e-14, 2.1e-13, 2.3e-14)
    assert uz[0].params["turns"] == pytest.approx(1.0, rel=0, abs=1e-14)
    assert abs(m["torque"]) < 1e-14 and abs(m["twist"]) < 1e-14
    assert 0.1 < m["extension"] < 0.15
    md = [p.monitors["mirror_distance"] for p in br.points[1:]]
    md = [d for d in md if np.isfinite(d)]
    assert len(md) > 50 and min(md[:-1]) > 0  # positive until the crossing


def test_invariants_along_the_buckled_branch(half, full):
    # All three follow the discretisation: error estimates are <= 3e-10 (30 x 5) and 2e-7
    # (20 x 4); measured per point |q| - 1 <= 0.16 err, spread of H <= 43 err, twist-moment
    # residual <= 4.1 err (up to 2.9e-11, 6.3e-9, 1.2e-10 on the half rod; 7.2e-9, 2.7e-6,
    # 5.1e-8 on the full rod). Tolerances ~10x those ratios.
    for _, _, _, br in (half, full):
        for p in br.points:
            m, err = p.monitors, max(p.error, 1e-10)
            assert m["quat_norm_error"] < 2 * err
            assert m["hamiltonian_spread"] < 400 * err
            assert m["twist_moment_residual"] < 40 * err
    # measured 2.5e-12 (the phase condition holds it at 0 up to Newton's tolerance)
    assert max(abs(p.params["phase_force"]) for p in full[3].points) < 3e-11


def test_linking_twist_plus_writhe(half):
    prob, cont, _, br = half
    valid = [p for p in br.points if p.monitors["fuller_valid"] == 1.0]
    invalid = [p for p in br.points if p.monitors["fuller_valid"] == 0.0]
    assert len(valid) > 100 and invalid  # the loop-tip tangent approaches -e_z at the end
    for p in valid:
        assert abs(p.monitors["link_defect"]) < 3e-11  # n = Tw + Wr_Fuller (measured 3.4e-12)
    for p in valid[::8] + invalid:
        md = p.monitors["mirror_distance"]
        if abs(md) < 1.5e-3:  # quadrature of the 1/d² kernel capped there (see monitors.gauss)
            continue
        wg = monitors.gauss(monitors.view(cont.solution(p), prob.layout))
        # n = Tw + Wr_Gauss: measured 1.7e-9 (the points nearest to contact: the quadrature
        # of the 1/d² kernel), and Gauss = Fuller where Fuller is valid: 5.7e-12
        assert abs(p.params["turns"] - p.monitors["twist"] - wg) < 2e-8
        if p.monitors["fuller_valid"]:
            assert abs(wg - p.monitors["writhe"]) < 6e-11
    # where Fuller is flagged the monitor says so: its margin is below the threshold
    assert all(p.monitors["fuller_margin"] <= monitors.FULLER_THRESHOLD for p in invalid)
    for p in br.special:
        if p.type != "UZ":  # at UZ the rod crosses itself: the closed curve's writhe jumps
            assert abs(p.monitors["link_defect_gauss"]) < 3e-11  # measured 2.5e-12


def test_half_and_full_rod_agree(half, full):
    h, f = half[3], full[3]
    assert abs(half[2][0].params["turns"] - full[2][0].params["turns"]) < 1e-12  # meas. 3.4e-14
    pairs = list(
        zip(
            _special(h, "LP") + _special(h, "UZ"),
            _special(f, "LP") + _special(f, "UZ"),
            strict=True,
        )
    )
    assert len(pairs) == 3
    # The full rod's (20 x 4) error estimate is 2e-8 to 1e-7 at these points, but what is
    # compared converges faster (parameters and end values: Gauss superconvergence, h^8);
    # measured: turns <= 2.5e-13, extension/torque/twist/energy <= 6.4e-12, writhe (an
    # interior quadrature) <= 9.9e-11. Tolerances ~15-40x those.
    tol = {"extension": 1e-10, "torque": 1e-10, "twist": 1e-10, "writhe": 2e-9, "energy": 1e-10}
    for a, b in pairs:
        assert abs(a.params["turns"] - b.params["turns"]) < 1e-11
        for k, t in tol.items():
            assert abs(a.monitors[k] - b.monitors[k]) < t, k


def test_half_rod_centreline_is_the_collocated_one(half):
    """The half rod does not collocate R: the recovered interval values must satisfy the
    collocation equations of R' = d3 (derivative of the interval polynomial = ℓ d3 at every
    Gauss point), start at the clamp and end on the symmetry axis (R(L/2)·b = 0)."""
    prob, cont, _, br = half
    coll = cont.coll
    B = coll.basis
    for pt in _special(br, "LP") + _special(br, "UZ"):
        sol = cont.solution(pt)
        P = monitors._centreline_coefficients(sol, 0)  # (NTST, m+1, 3)
        _, Xs = coll.unpack(pt.u, 0)
        d3 = monitors.directors_np(Xs[..., :4].reshape(-1, 4))[:, :, 2].reshape(*Xs.shape[:2], 3)
        h = np.diff(coll.segment_mesh(pt.mesh, 0)) * 0.5  # σ → arc length (L/2)
        deriv = np.einsum("ki,jin->jkn", B.D, P) / h[:, None, None]
        # rounding, amplified by 1/h in the derivative: measured 1.1e-13; the end values
        # 8.3e-17 and 5.6e-17 (|R| <= 0.5)
        assert np.max(np.abs(deriv - d3)) < 1e-12
        assert np.max(np.abs(P[0, 0])) == 0.0
        end = P[-1].T @ B.E  # R(L/2) from the last interval polynomial
        n = pt.params["turns"]
        b = np.array([-np.sin(np.pi * n), np.cos(np.pi * n), 0.0])  # e_z × symmetry axis
        assert abs(end @ b) < 1e-15 and abs(end[2] - 0.5 * pt.monitors["extension"]) < 1e-15


def test_mirror_distance_of_the_half_equals_the_whole_rods(half):
    """The half rod's stop event from its computed half alone (partners as images under the
    π rotation) against the generic partner distance on the whole mirrored rod."""
    prob, cont, _, br = half
    checked = 0
    for p in br.points[1::3]:
        sol = cont.solution(p)
        whole = monitors.mirror_distance(monitors.view(sol, prob.layout))
        part = monitors.mirror_distance_half(monitors.half_view(sol, prob.layout))
        if np.isnan(whole):
            assert np.isnan(part)  # no neck in either
            continue
        assert part == pytest.approx(whole, rel=0, abs=5e-14)  # measured 4.6e-15
        checked += 1
    assert checked > 20


def test_half_rod_monitors_from_the_half_equal_the_whole_rods(half):
    """Every per-point monitor of the half rod comes from its computed half (integrals doubled
    by the π-rotation symmetry): equal to the generic monitors of the whole mirrored rod."""
    prob, cont, _, br = half
    checked = 0
    for p in br.points[1::5]:
        v = monitors.view(cont.solution(p), prob.layout)
        fw, tw, ham = monitors.fuller(v), monitors.twist(v), monitors.hamiltonian(v)
        whole = {
            "extension": monitors.extension(v),
            "torque": monitors.torque(v),
            "twist": tw,
            "writhe": fw.writhe,
            "fuller_margin": fw.min_one_plus_cos,
            "energy": monitors.energy(v),
            "hamiltonian": ham[0],
            "hamiltonian_spread": np.ptp(ham),
            "quat_norm_error": np.max(np.abs(np.linalg.norm(v.q, axis=1) - 1)),
            "twist_moment_residual": monitors.twist_moment_residual(v, tw),
            "mirror_distance": monitors.mirror_distance(v),
        }
        for name, ref in whole.items():
            got = p.monitors[name]
            if np.isnan(ref):
                assert np.isnan(got), name
            else:
                # rounding: the monitors are compiled, the whole rod's are numpy (energy ~36
                # agrees to 4e-14 relative; the largest difference is 0.59 of this tolerance,
                # the spread of H, a difference of O(1) values)
                assert got == pytest.approx(ref, rel=1e-13, abs=1e-12), name
        assert p.monitors["fuller_valid"] == float(fw.valid)
        checked += 1
    assert checked > 20


def _kernel_vs_numpy(prob, cont, points):
    """Largest differences of the compiled monitor kernel from the numpy reference."""
    half = prob.layout.formulation == "half"
    worst = dict.fromkeys(("fields", "twist", "energy", "fuller", "margin", "hamiltonian"), 0.0)
    for p in points:
        sol = cont.solution(p)
        kr = monitors.compiled(sol, prob.layout)
        v = (monitors.half_view if half else monitors.view)(sol, prob.layout, numpy=True)
        f = monitors.fuller(v)
        for a, b in ((kr.R, v.R), (kr.t, v.t), (kr.q, v.q), (kr.M, v.M)):
            worst["fields"] = max(worst["fields"], float(np.abs(a - b).max()))
        worst["twist"] = max(worst["twist"], abs(kr.twist - monitors.twist(v)))
        worst["energy"] = max(worst["energy"], abs(kr.energy / monitors.energy(v) - 1))
        if f.valid:  # near -e_z the integrand is peaked: rounding grows with 1/margin²
            worst["fuller"] = max(worst["fuller"], abs(kr.fuller - f.writhe))
        worst["margin"] = max(worst["margin"], abs(kr.fuller_den.min() - f.min_one_plus_cos))
        worst["hamiltonian"] = max(
            worst["hamiltonian"], float(np.abs(kr.hamiltonian - monitors.hamiltonian(v)).max())
        )
    return worst


def _assert_kernel_close(worst):
    # rounding only (another summation order). Measured on the two branches: fields 7.1e-15
    # (|M| ~ 10), twist 6.2e-15, energy 5.1e-14 relative, margin 4.4e-16, H 1.4e-13, Fuller
    # 4.4e-15 (8.4e-12 on a longer anisotropic branch: the integrand peaks as the margin falls)
    assert worst["fields"] < 1e-13 and worst["twist"] < 1e-13 and worst["energy"] < 5e-13
    assert worst["fuller"] < 1e-10 and worst["margin"] < 1e-14
    assert worst["hamiltonian"] < 1e-12


def test_compiled_monitors_equal_the_numpy_reference_half_rod(half):
    prob, cont, _, br = half
    _assert_kernel_close(_kernel_vs_numpy(prob, cont, br.points[1::4]))


def test_compiled_monitors_equal_the_numpy_reference_anisotropic_rod():
    prob = scenes.twisted_rod(
        rod={"twist_stiffness": K3, "bending_stiffness_2": 1.02},
        load={"tension": F},
        turns=NC - 0.05,
    )
    assert prob.layout.formulation == "full"
    coll = Collocation(prob, 20, 4, ["turns"] + prob.free)
    st = Settings(
        "turns",
        ds=0.05,
        ds_max=0.5,
        max_steps=40,
        bounds={"turns": (-1, NC + 0.05)},
        bp_test="subspace",
    )
    cont = Continuer(coll, make_corrector("newton", 1e-10, 8), st, prob.parameters)
    straight = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    cont.set.bounds, cont.set.max_steps = {"turns": (-5.0, 20.0)}, 60
    cont.set.events = [Event("mirror_distance", 0.0, stop=True)]
    br = cont.switch([p for p in straight.special if p.type == "BP"][0])[0]
    assert len(br.points) > 40
    _assert_kernel_close(_kernel_vs_numpy(prob, cont, br.points[1::3]))


def test_scalar_evaluation_of_the_view_equals_the_vectorised_one(half):
    """RodView.scalar_at (plain Python, used to refine the mirror distance) against
    RodView.at (numpy) at breaks, inside pieces and beyond the ends: rounding only, amplified
    by 1/h per derivative on pieces of h ~ 1e-2 (measured 0, 3e-13, 1e-10 relative for the
    value and the first two derivatives; the second only steers Newton's steps)."""
    prob, cont, _, br = half
    v = monitors.half_view(cont.solution(br.points[len(br.points) // 2]), prob.layout)
    b = v.grid.breaks
    pts = [b[0], b[3], 0.5 * (b[5] + b[6]), b[-1], b[-1] + 1e-3, b[0] - 1e-3]
    for name in ("R", "t"):
        ref = v.at(name, v.grid.locate(np.array(pts)), 2)  # (3, n, 3)
        for k, s in enumerate(pts):
            got = np.array(v.scalar_at(name, s, 2))
            scale = np.abs(ref[:, k]).max(axis=1, keepdims=True) + 1.0
            tol = np.array([[1e-14], [3e-12], [1e-9]])
            assert np.all(np.abs(got - ref[:, k]) <= tol * scale), (name, s)
