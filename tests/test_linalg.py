"""The condensed factorisation against the assembled dense matrix (numpy as the reference)."""

import itertools

import numpy as np
import pytest

from rodcont.collocation import Collocation, Evaluator
from rodcont.condensation import BatchedBlocks, CondensedBordered, LapackBlocks
from rodcont.linalg import _perm_parity, bordered_solver
from rodcont.problems import elastica
from rodcont.rod import scenes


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


@pytest.mark.parametrize("case, blocks", [("rod", LapackBlocks), ("elastica", BatchedBlocks)])
def test_condensed_solves_and_determinant_match_dense(case, blocks):
    if case == "rod":  # interval blocks of 40 rows: LAPACK loop
        prob = scenes.twisted_rod(rod={"twist_stiffness": 1.5}, load={"tension": 10.0})
        coll, jnz, border, M = _system(prob, ["turns"] + prob.free, 20, 4)
    else:  # blocks of 16 rows: numpy batched
        prob = elastica.build()
        coll, jnz, border, M = _system(prob, ["P", "Q"], 20, 4)
    bm = bordered_solver(coll)
    assert isinstance(bm, CondensedBordered)
    rng = np.random.default_rng(8)
    b = rng.standard_normal(coll.size)
    f = bm.factor(jnz, border, b)
    assert isinstance(f.blocks, blocks)
    scale = np.linalg.cond(M)
    tol = 1e-14 * scale
    x = np.linalg.solve(M, b)
    assert np.max(np.abs(f.presolved - x)) <= tol * np.max(np.abs(x))
    assert np.max(np.abs(f.solve(b) - x)) <= tol * np.max(np.abs(x))
    xt = np.linalg.solve(M.T, b)
    assert np.max(np.abs(f.solve(b, transpose=True) - xt)) <= tol * np.max(np.abs(xt))
    B = rng.standard_normal((coll.size, 3))
    for tr in (False, True):
        X = f.solve(B, transpose=tr)
        for j in range(3):
            assert np.max(np.abs(X[:, j] - f.solve(B[:, j], transpose=tr))) <= 1e-12 * np.max(
                np.abs(X[:, j]))
    sign, logdet = f.slogdet()
    ref_sign, ref_logdet = np.linalg.slogdet(M)
    assert sign == ref_sign
    assert abs(logdet - ref_logdet) <= 1e-9 * max(1.0, abs(ref_logdet))
