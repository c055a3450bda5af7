"""Anisotropic section (full rod, K2 = K0 (1 + δ)): the two close branch points of the straight
branch are both found and told apart, even when they are closer than one continuation step."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq
from threadpoolctl import threadpool_limits

from rodcont.collocation import Collocation, Evaluator
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import make_corrector
from rodcont.rod import scenes
from rodcont.rod.monitors import view
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess
from rodcont.solvers import bordered_solver

F, K3 = 10.0, 1.5  # AUTO-07p's twisted-rod figures (auto07p.md)
NC = critical_turns(F, 1.0, K3, 1.0)
DS = 0.5  # arclength step: about 0.05 turn, 5-10 times the distance of the two BPs


def _problem(delta):
    return scenes.twisted_rod(
        rod={"bending_stiffness_2": 1.0 + delta, "twist_stiffness": K3}, load={"tension": F}
    )


@cache
def reference_branch_points(delta, ntst=20, ncol=4):
    """Zeros of det [F_u; e_n] of the exact straight solution at fixed n (no continuation):
    scan in n, then bisection on the sign (brentq) to 1e-13. Cached: several tests use it."""
    prob = _problem(delta)
    coll = Collocation(prob, ntst, ncol, ["turns"] + prob.free)
    mesh, bm = coll.uniform_mesh(), bordered_solver(coll)
    e = np.zeros(coll.size)
    e[coll.n_states_total] = 1.0

    def sign(n):
        prob.parameters["turns"] = n
        ev = Evaluator(coll, coll.param_vector(prob.parameters), mesh)
        _, J = ev(initial_guess(coll, prob, mesh))
        return bm.factor(J.copy(), e).slogdet()[0]

    ns = np.linspace(NC - 0.02, NC + 0.05, 141)
    sg = [sign(n) for n in ns]
    return tuple(
        brentq(sign, ns[i], ns[i + 1], xtol=1e-13) for i in range(len(ns) - 1) if sg[i] != sg[i + 1]
    )


def linearised_determinant(n, K2, f=F, K1=1.0, K3_=K3, L=1.0):
    """Shooting determinant of the linearised clamped rod (independent of the rod model: no
    quaternions, no collocation).

    Body-frame Kirchhoff equations n' + u x n = 0, m' + u x m + d3 x n = 0 with
    m = (K1 u1, K2 u2, K3 u3), linearised about the straight twisted rod u = (0, 0, tau),
    n = (0, 0, f), tau = 2 pi n_turns / L: u1, u2 and the lateral force n1, n2, the small
    rotation theta of the frame (theta' = du - u0 x theta) and the lateral deflection in body
    axes W = X + iY (R' = d3, rotated into the twisting frame: W' = theta2 - i theta1
    - i tau W). Constant coefficients, so y(L) = expm(A L) y(0). Clamps: theta = W = 0 at both
    ends; the four free starting values (u1, u2, n1, n2) give the 4 x 4 determinant of
    (theta, W)(L), zero at the branch points."""
    tau = 2 * np.pi * n / L
    A = np.zeros((8, 8))  # y = (u1, u2, n1, n2, theta1, theta2, X, Y)
    A[0, 3], A[0, 1] = 1 / K1, -tau * (K3_ - K2) / K1  # K1 u1' = n2 - tau (K3 - K2) u2
    A[1, 2], A[1, 0] = -1 / K2, -tau * (K1 - K3_) / K2  # K2 u2' = -n1 - tau (K1 - K3) u1
    A[2, 3], A[2, 1] = tau, -f  # n1' = tau n2 - f u2
    A[3, 2], A[3, 0] = -tau, f  # n2' = -tau n1 + f u1
    A[4, 0], A[4, 5] = 1.0, tau  # theta1' = u1 + tau theta2
    A[5, 1], A[5, 4] = 1.0, -tau  # theta2' = u2 - tau theta1
    A[6, 5], A[6, 7] = 1.0, tau  # X' = theta2 + tau Y
    A[7, 4], A[7, 6] = -1.0, -tau  # Y' = -theta1 - tau X
    return np.linalg.det(expm(A * L)[4:, :4])


def linearised_branch_points(delta):
    g = lambda n: linearised_determinant(n, 1.0 + delta)  # noqa: E731
    ns = np.linspace(NC - 0.02, NC + 0.05, 71)  # steps 0.001, below the splitting
    with threadpool_limits(limits=1, user_api="blas"):  # 8 x 8 products: threads only cost
        v = [g(n) for n in ns]
        return [
            brentq(g, ns[i], ns[i + 1], xtol=1e-15, rtol=1e-15)
            for i in range(len(ns) - 1)
            if np.sign(v[i]) != np.sign(v[i + 1])
        ]


@pytest.mark.parametrize(
    "f, K1, K3_, L",
    [(F, 1.0, K3, 1.0), (2.5, 1.7, 1.3, 3.0), (0.0, 1.7, 0.8, 2.0), (100.0, 1.0, 0.7, 1.0)],
)
def test_linearised_rod_has_the_closed_form_double_point_when_isotropic(f, K1, K3_, L):
    """critical_turns against the linearised rod (another route to it: the body-frame
    equations in the turns n directly, M = K3 tau entering through u x m): for K2 = K1 the
    determinant does not change sign (rotational symmetry: a double point) and has a double
    zero at n_c: det ~ c (n - n*)^2 with |n* - n_c| ~ sqrt(det(n_c) / c), measured 5.8e-15,
    4.7e-15, 1.6e-15, 4.7e-16 relative to n_c."""
    nc = critical_turns(f, K1, K3_, L)
    det = lambda n: linearised_determinant(n, K1, f=f, K1=K1, K3_=K3_, L=L)  # noqa: E731
    with threadpool_limits(limits=1, user_api="blas"):
        # (n_c itself not sampled: at a double zero the computed sign is rounding)
        assert all(det(n) > 0 for n in nc * np.linspace(0.95, 1.05, 100))
        h = 1e-3 * nc
        c = 0.5 * (det(nc + h) + det(nc - h)) / h**2
        assert np.sqrt(max(det(nc), 0.0) / c) < 1e-13 * nc


@pytest.mark.parametrize("delta", [0.005, 0.01, 0.02])
def test_reference_branch_points_against_the_linearised_rod(delta):
    """The rod model's pair (fixed-n determinant, 20 x 4) against the independent linearised
    rod: measured 8.7e-12 - 9.3e-12 below it for the three δ, the discretisation (2.2e-9 at
    10 x 4, 5e-14 at 20 x 5 for δ = 0.01: order 8, Gauss superconvergence). Tolerance 1e-10."""
    exact = linearised_branch_points(delta)
    assert len(exact) == 2
    for r, e in zip(reference_branch_points(delta), exact, strict=True):
        assert abs(r - e) < 1e-10


def straight_branch(delta, bp_test, ds=DS):
    prob = _problem(delta)
    coll = Collocation(prob, 20, 4, ["turns"] + prob.free)
    st = Settings(
        "turns", ds=ds, ds_max=ds, max_steps=60, bounds={"turns": (-1, NC + 0.1)}, bp_test=bp_test
    )
    cont = Continuer(coll, make_corrector("newton", 1e-10, 8), st, prob.parameters)
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    steps = np.diff([p.params["turns"] for p in br.points if not p.type])
    return cont, br, [p for p in br.special if p.type == "BP"], float(np.median(steps))


@pytest.mark.parametrize("delta", [0.01, 0.02])
def test_reference_branch_points_split_from_the_isotropic_one(delta):
    ref = reference_branch_points(delta)
    assert len(ref) == 2
    gap = ref[1] - ref[0]
    # splitting linear in δ: measured gap/δ = 0.532, 0.536, 0.543 at δ = 0.005, 0.01, 0.02
    assert 0.5 * delta < gap < 0.58 * delta
    # and → n_c(isotropic) as δ → 0: measured (n - n_c)/δ = 0.21 and 0.75 (0.74-0.75 at each δ)
    assert all(abs(r - NC) < 0.8 * delta for r in ref)


@pytest.mark.parametrize("delta", [0.01, 0.02])
def test_both_close_branch_points_found_with_the_subspace_test(delta):
    ref = reference_branch_points(delta)
    cont, br, bps, dn = straight_branch(delta, "subspace")
    assert dn > 3 * (ref[1] - ref[0])  # the pair lies inside one step
    assert [p.label for p in bps] == ["BP1", "BP2"]
    for p, r in zip(bps, ref, strict=True):
        # measured <= 1.9e-13 (δ = 0.01, 0.02; the reference is bisected to 1e-13): 2e-12
        assert abs(p.params["turns"] - r) < 2e-12
    # the two are different bending modes: switching follows two different buckled branches
    dirs = []
    for bp in bps:
        cont.set.bounds = {"turns": (-1.0, 3.0)}
        cont.set.max_steps = 4
        b = cont.switch(bp)[0]
        R = view(cont.solution(b.points[-1]), cont.coll.bvp.layout).pp("R")(0.5)
        mid = np.array(R[:2])
        dirs.append(mid / np.linalg.norm(mid))
    assert abs(dirs[0] @ dirs[1]) < 0.2  # midpoint deflections about 90° apart


@pytest.mark.parametrize("delta, ds", [(0.005, 2.0), (0.01, 0.8)])
def test_close_branch_points_found_with_steps_far_larger_than_their_distance(delta, ds):
    """Steps of 0.08-0.2 turn, 15-75 times the distance of the pair: the reduced eigenvalues
    at the step's end, in the bases of its start, are then a complex pair, and the test halves
    the step at converged midpoints until each half tells them apart (without that, both
    were missed at 0.07 turn and above)."""
    ref = reference_branch_points(delta)
    _, _, bps, dn = straight_branch(delta, "subspace", ds=ds)
    assert dn > 14 * (ref[1] - ref[0])
    assert [p.label for p in bps] == ["BP1", "BP2"]
    for p, r in zip(bps, ref, strict=True):
        assert abs(p.params["turns"] - r) < 2e-12  # measured <= 2.0e-13, as with small steps


@pytest.mark.xfail(
    strict=True,
    reason="engine: the default BP test is the sign of the bordered "
    "determinant, which changes twice inside one step and so sees neither BP; "
    "use continuation.bp_test: subspace",
)
@pytest.mark.parametrize("delta", [0.01, 0.02])
def test_both_close_branch_points_found_with_the_determinant_test(delta):
    ref = reference_branch_points(delta)
    _, _, bps, dn = straight_branch(delta, "determinant")
    assert dn > 3 * (ref[1] - ref[0])
    assert len(bps) == 2
