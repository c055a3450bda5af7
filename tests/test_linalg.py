"""The factorisations of the bordered matrix against the assembled dense matrix (numpy as the
reference)."""

import itertools

import casadi as ca
import numpy as np
import pytest

from rodcont.banded import BandedBordered
from rodcont.bvp import BVP
from rodcont.collocation import Collocation, Evaluator
from rodcont.condensation import BatchedBlocks, CondensedBordered, LapackBlocks, collocation_blocks
from rodcont.linalg import _perm_parity
from rodcont.problems import bratu, elastica
from rodcont.rod import scenes
from rodcont.solvers import bordered_solver


def _inversions_parity(p) -> int:
    n = sum(1 for i, j in itertools.combinations(range(len(p)), 2) if p[i] > p[j])
    return -1 if n % 2 else 1


def test_permutation_parity_matches_inversion_count():
    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 7, 64, 200):
        for _ in range(20):
            p = rng.permutation(n)
            assert _perm_parity(p) == _inversions_parity(p)


def _system(prob, free, ntst, ncol):
    coll = Collocation(prob, ntst, ncol, free)
    mesh = coll.uniform_mesh()
    ev = Evaluator(coll, coll.param_vector(prob.parameters), mesh)
    rng = np.random.default_rng(5)
    u = 0.3 * rng.standard_normal(coll.size)
    _, jnz = ev(u)
    border = rng.standard_normal(coll.size)
    rows, colind, (nr, nc) = coll.jac_sparsity
    M = np.zeros((nc, nc))
    M[np.asarray(rows), np.repeat(np.arange(nc), np.diff(colind))] = jnz
    M[-1] = border
    return coll, jnz.copy(), border, M


def _periodic():
    """u'' = −λ e^u with u, u' periodic and ∫ u = c (c free): conditions coupling the two
    ends and an integral, i.e. global rows of the banded chain."""
    prob = BVP("periodic", parameters={"lambda": 1.0, "c": 0.1})
    prob.add_segment("x", ["u", "v"], lambda s, x, p: [x["v"], -p["lambda"] * ca.exp(x["u"])])
    prob.add_conditions("periodic", lambda a, b, p: [a["u"] - b["u"], a["v"] - b["v"]])
    prob.add_integral("mean", lambda s, x, p: x["u"] - p["c"])
    return prob


def _rod():
    return scenes.twisted_rod(rod={"twist_stiffness": 1.5}, load={"tension": 10.0})


CASES = {  # name: (problem, free parameters, NTST, NCOL)
    "bratu": (lambda: bratu.build(), ["lambda"], 10, 4),
    "bratu2": (lambda: bratu.build(segments=2), ["lambda"], 5, 3),
    "periodic": (_periodic, ["lambda", "c"], 8, 3),
    "elastica": (lambda: elastica.build(), ["P", "Q"], 20, 4),
    "rod": (_rod, None, 20, 4),
}


def _solver(kind, coll):
    if kind == "banded":
        return BandedBordered(coll.jac_sparsity, coll.chain_blocks())
    chain = coll.chain_blocks() if kind == "condensed+band" else None
    return CondensedBordered(coll.jac_sparsity, collocation_blocks(coll), chain)


@pytest.mark.parametrize(
    "case, kind",
    [
        ("bratu", "banded"),
        ("bratu2", "banded"),
        ("periodic", "banded"),
        ("elastica", "banded"),
        ("elastica", "condensed+band"),
        ("rod", "condensed+band"),
        ("rod", "condensed"),
        ("periodic", "condensed+band"),
    ],
)
def test_factorisations_match_the_dense_matrix(case, kind):
    """Solves, transposed solves, several right-hand sides and sign/log|det| of every
    factorisation against numpy on the assembled matrix (random point: a generic matrix)."""
    build, free, ntst, ncol = CASES[case]
    prob = build()
    coll, jnz, border, M = _system(prob, free or ["turns"] + prob.free, ntst, ncol)
    f = _solver(kind, coll).factor(jnz, border, None)
    if kind != "banded":
        assert all(
            isinstance(
                blk,
                LapackBlocks if coll.ncol * max(s.n for s in prob.segments) > 16 else BatchedBlocks,
            )
            for blk in f.blocks
        )
    rng = np.random.default_rng(8)
    b = rng.standard_normal(coll.size)

    def backward_error(A, x):  # normwise (∞), independent of cond(M) (up to 6e7 here)
        return np.max(np.abs(A @ x - b)) / (
            np.abs(A).sum(axis=1).max() * np.abs(x).max() + np.abs(b).max()
        )

    # backward stable: measured <= 1.2e-16 over the cases (numpy's LU: 6.3e-17)
    for tr in (False, True):
        assert backward_error(M.T if tr else M, f.solve(b, transpose=tr)) <= 1e-15
    B = rng.standard_normal((coll.size, 3))
    for tr in (False, True):
        X = f.solve(B, transpose=tr)
        for j in range(3):  # measured <= 1.5e-13 relative (the rod, cond 6e7)
            assert np.max(np.abs(X[:, j] - f.solve(B[:, j], transpose=tr))) <= 1e-12 * np.max(
                np.abs(X[:, j])
            )
    # the Newton corrector's call: the right-hand side solved during the factorisation
    g = _solver(kind, coll).factor(jnz, border, b)
    got = g.presolved if g.presolved is not None else g.solve(b)
    assert backward_error(M, got) <= 1e-15  # measured <= 1.2e-16
    sign, logdet = f.slogdet()
    ref_sign, ref_logdet = np.linalg.slogdet(M)
    assert sign == ref_sign
    assert abs(logdet - ref_logdet) <= 2e-14 * max(1.0, abs(ref_logdet))  # measured 2e-15


def test_solver_choice():
    """Small blocks: one banded LU; the rod's 28-row blocks: condensation."""
    for case, expect in (
        ("bratu", BandedBordered),
        ("elastica", BandedBordered),
        ("rod", CondensedBordered),
    ):
        build, free, ntst, ncol = CASES[case]
        prob = build()
        coll = Collocation(prob, ntst, ncol, free or ["turns"] + prob.free)
        assert isinstance(bordered_solver(coll), expect)
