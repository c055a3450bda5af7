"""Branch points that the determinant test misses: close pairs and double points.

Two weakly coupled Dirichlet problems u'' + λu − u³ = 0, w'' + (1+δ)λw − w³ + c u w = 0 have
branch points of the trivial branch at λ = π²/(1+δ) and λ = π² (closed form: the linearisation
decouples at u = w = 0). With a step larger than their distance the sign of the bordered
determinant changes twice and AUTO-07p-style detection sees nothing; at δ = 0 the point is
double (two kernel directions) and the determinant never changes sign.
"""

import math

import numpy as np
import pytest

from rodcont.bvp import BVP


def two_mode(delta: float) -> BVP:
    p = BVP("two_mode", parameters={"lam": 8.0})
    p.add_segment(
        "s",
        ["u", "up", "w", "wp"],
        lambda s, x, q: [
            x["up"],
            -q["lam"] * x["u"] + x["u"] ** 3,
            x["wp"],
            -(1 + delta) * q["lam"] * x["w"] + x["w"] ** 3 + 0.1 * x["u"] * x["w"],
        ],
        guess=lambda s, q: np.zeros((len(s), 4)),
    )
    p.add_conditions("dirichlet", lambda a, b, q: [a["u"], b["u"], a["w"], b["w"]])
    p.add_monitor("up0", lambda sol: sol.start("up"))
    return p


def _bps(continuer, delta, test, ds):
    cont, start = continuer(
        two_mode(delta),
        10,
        4,
        ["lam"],
        ds=ds,
        ds_max=ds,
        max_steps=40,
        bounds={"lam": (7.0, 12.0)},
        adapt_every=0,
        bp_test=test,
    )
    br = cont.follow(start)
    return [p for p in br.special if p.type == "BP"]


@pytest.mark.parametrize("delta", [0.01, 0.002])
def test_close_pair_found_and_told_apart(continuer, delta):
    exact = sorted([math.pi**2 / (1 + delta), math.pi**2])
    step = 0.5  # 5x to 25x the distance between the two branch points
    assert step > exact[1] - exact[0]
    assert _bps(continuer, delta, "determinant", step) == []  # the failure we fix
    bps = _bps(continuer, delta, "subspace", step)
    assert [p.label for p in bps] == ["BP1", "BP2"]
    for p, lam in zip(bps, exact, strict=True):
        assert abs(p.params["lam"] - lam) < 7e-10  # discretisation error: measured <= 7.4e-11
        assert p.multiplicity == 1


def test_switching_at_each_of_a_close_pair_follows_its_own_mode(continuer):
    cont, start = continuer(
        two_mode(0.01),
        10,
        4,
        ["lam"],
        ds=0.5,
        ds_max=0.5,
        max_steps=40,
        bounds={"lam": (7.0, 12.0)},
        adapt_every=0,
        bp_test="subspace",
    )
    br = cont.follow(start)
    bp1, bp2 = [p for p in br.special if p.type == "BP"]
    cont.set.max_steps = 5
    cont.set.ds = 0.05
    b1 = cont.switch(bp1)[0]
    b2 = cont.switch(bp2)[0]
    # mode 1 (λ = π²/1.01) buckles w only, mode 2 (λ = π²) buckles u (w follows through the
    # coupling only at second order)
    sol1, sol2 = cont.solution(b1.points[-1]), cont.solution(b2.points[-1])
    # u = 0 is an invariant subspace of the equations: measured |u| <= 7.8e-49 on mode 1
    assert np.max(np.abs(sol1.nodes("w"))) > 0.05 and np.max(np.abs(sol1.nodes("u"))) < 1e-30
    assert np.max(np.abs(sol2.nodes("u"))) > 0.05


def test_double_branch_point_is_seen_with_multiplicity_two(continuer):
    assert _bps(continuer, 0.0, "determinant", 0.3) == []
    bps = _bps(continuer, 0.0, "subspace", 0.3)
    assert len(bps) == 1
    assert bps[0].multiplicity == 2
    assert abs(bps[0].params["lam"] - math.pi**2) < 7e-10  # measured 7.4e-11


def test_subspace_test_agrees_with_determinant_on_simple_points(continuer):
    a = [p.params["lam"] for p in _bps(continuer, 0.2, "determinant", 0.2)]
    b = [p.params["lam"] for p in _bps(continuer, 0.2, "subspace", 0.2)]
    assert len(a) == len(b) == 2
    # the same points on the same discretisation: only the location differs; measured 3.6e-15
    np.testing.assert_allclose(a, b, rtol=0, atol=2e-13)


def test_subspace_bases_are_paired():
    """The bases of the subspace test span the smallest singular directions and are paired:
    Vᵀ M⁻¹ U is diagonal (else two close reduced eigenvalues can form a complex pair across a
    step and both branch points are missed), with the inverse singular values on it."""
    from rodcont.bifurcation import nullspace_bases
    from rodcont.linalg import DenseLU

    rng = np.random.default_rng(5)
    Q1, _ = np.linalg.qr(rng.standard_normal((30, 30)))
    Q2, _ = np.linalg.qr(rng.standard_normal((30, 30)))
    s = np.concatenate([[1e-4, 1.1e-4], np.linspace(1.0, 3.0, 28)])  # a close smallest pair
    M = Q1 @ np.diag(s) @ Q2.T
    V, U, sigma = nullspace_bases(DenseLU(np.asfortranarray(M)), None, 2, 30, rounds=3)[:3]
    H = V.T @ np.linalg.solve(M, U)
    # measured: off-diagonal 1.5e-16 of the diagonal, the singular values to 2.2e-12 (three
    # rounds of inverse iteration), the σ returned equal to that diagonal bit for bit
    assert np.max(np.abs(H - np.diag(np.diag(H)))) <= 2e-15 * np.max(np.abs(H))
    np.testing.assert_allclose(
        sorted(np.abs(np.diag(H))), [1 / 1.1e-4, 1 / 1e-4], rtol=2e-11, atol=0
    )
    # the σ returned are that diagonal: the point's reduced matrix diag(1/σ) without a solve
    np.testing.assert_allclose(np.diag(H), sigma, rtol=1e-14, atol=0)


def test_small_eigensolver_and_the_warm_reduced_matrix():
    """The subspace test's 2 × 2 eigensolver (LAPACK dgeev) on real and complex spectra, and
    the step's reduced matrix that rides along in the bases' solve equals an explicit one."""
    from rodcont.bifurcation import _eig, nullspace_bases
    from rodcont.linalg import DenseLU

    rng = np.random.default_rng(8)
    for H in (
        np.array([[1.0, 0.3], [0.2, -0.5]]),
        np.array([[0.0, -2.0], [1.0, 0.1]]),
        rng.standard_normal((4, 4)),
    ):
        w, Y = _eig(H)
        ref = np.linalg.eigvals(H)
        # both LAPACK dgeev: measured 0; unit vectors 1.1e-16, residual 4.6e-16 of |H|
        np.testing.assert_allclose(np.sort_complex(w), np.sort_complex(ref), rtol=1e-14, atol=0)
        np.testing.assert_allclose(np.linalg.norm(Y, axis=0), 1.0, rtol=2e-15, atol=0)
        assert np.abs(H @ Y - Y * w).max() <= 5e-15 * np.abs(H).max()
    M = rng.standard_normal((30, 30))
    a = nullspace_bases(DenseLU(np.asfortranarray(M)), None, 2, 30)
    M2 = M + 1e-3 * rng.standard_normal((30, 30))  # the next point's matrix
    b = nullspace_bases(DenseLU(np.asfortranarray(M2)), a, 2, 30)
    assert b.warm_V is a.V and b.warm_U is a.U
    explicit = a.V.T @ np.linalg.solve(M2, a.U)
    # measured 0 (the same products): rounding only
    np.testing.assert_allclose(b.warm_H, explicit, rtol=1e-13, atol=1e-15 * np.abs(explicit).max())
