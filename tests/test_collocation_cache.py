"""The cached, batched numeric helpers of Collocation: independent of the call history, right
for segments of different sizes (a size group that is not consecutive)."""

import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.sparse import csc_array, vstack
from scipy.sparse.linalg import spsolve

from rodcont.bvp import BVP
from rodcont.collocation import Collocation, Evaluator
from rodcont.problems import bratu


def _sizes_2_1_2() -> BVP:
    p = BVP("sizes", parameters={"lambda": 0.5})

    def bratu(s, x, q):
        return [x["v"], -q["lambda"] * ca.exp(x["u"])]

    p.add_segment("a", ["u", "v"], bratu, length=0.4)
    p.add_segment("b", ["w"], lambda s, x, q: [x["w"] * 0 + 1.0], length=0.5)
    p.add_segment("c", ["u", "v"], bratu, length=0.6)
    p.add_conditions(
        "bc",
        lambda a, b, q: [
            a["a", "u"],
            b["c", "u"],
            a["b", "w"],
            b["a", "u"] - a["c", "u"],
            b["a", "v"] - a["c", "v"],
        ],
    )
    return p


@pytest.fixture(scope="module")
def prob():
    return _sizes_2_1_2()


@pytest.fixture(scope="module")
def coll(prob):
    return Collocation(prob, 6, 3, ["lambda"])


def _higher_derivative(coll, u, mesh, si):
    """Reference in numpy for the compiled error terms: AUTO's |x^{(m+1)}| per interval
    (NTST, n) of segment ``si`` — the m-th derivative from the interval coefficients, its jumps
    2 |Δ x^{(m)}| / (h_j + h_{j+1}) averaged to the intervals — and the interval lengths."""
    sg = coll.segment_mesh(mesh, si)
    h = sg[1:] - sg[:-1]
    dm = np.einsum("i,jin->jn", coll.basis.Dm, u[coll._coeffs[si]]) / h[:, None] ** coll.ncol
    if coll.ntst == 1:
        return np.zeros_like(dm), h
    dd = 2 * np.abs(dm[1:] - dm[:-1]) / (h[:-1] + h[1:])[:, None]  # at interior nodes
    return np.concatenate([dd[:1], 0.5 * (dd[:-1] + dd[1:]), dd[-1:]]), h


def _mesh(rng, ntst, nseg):
    return np.concatenate(
        [np.r_[0.0, np.sort(rng.uniform(size=ntst - 1)), 1.0] for _ in range(nseg)]
    )


def test_results_do_not_depend_on_the_call_history(prob):
    used, fresh = (Collocation(prob, 6, 3, ["lambda"]) for _ in range(2))
    rng = np.random.default_rng(0)
    u, v = rng.normal(size=(2, used.size))
    mesh = _mesh(rng, 6, 3)
    used.error_estimate(u, mesh)
    used.adapted_mesh(u, mesh)
    mesh[3] = 0.5 * (mesh[2] + mesh[3])  # in place: the caches must see the change
    u[1] += 1.0
    assert used.error_estimate(u, mesh) == fresh.error_estimate(u, mesh)
    assert np.array_equal(used.adapted_mesh(u, mesh), fresh.adapted_mesh(u, mesh))
    assert used.error_estimate(v, mesh) == fresh.error_estimate(v, mesh)


def _bratu_exact(lam: float):
    """States (u, u') of the lower Bratu solution on [0, 1] (closed form, independent of the
    collocation): u = 2 ln(cosh(θ/4) / cosh(θ(x − 1/2)/2)), θ = √(2λ) cosh(θ/4)."""
    th = brentq(lambda t: t - math.sqrt(2 * lam) * math.cosh(t / 4), 1e-12, bratu.fold_theta())
    return lambda x: np.stack([bratu.exact_solution(th, x), -th * np.tanh(th * (x - 0.5) / 2)], -1)


def _solved(prob, ncol, meshes):
    """Collocation solution at fixed λ on the stacked per-segment ``meshes`` (dense Newton),
    its error estimate and its true largest error (Bratu on a = [0, 0.4] and c = [0.4, 1];
    w = σ/2 on b is represented exactly), sampled inside the intervals."""
    coll = Collocation(prob, len(meshes[0]) - 1, ncol, ["lambda"])
    mesh = np.concatenate(meshes)
    lam = prob.parameters["lambda"]
    ev = Evaluator(coll, coll.param_vector(prob.parameters), mesh)
    rows, colind, (nr, nc) = coll.jac_sparsity
    fix = csc_array(([1.0], ([0], [nc - 1])), shape=(1, nc))  # λ fixed
    u = coll.from_function(
        mesh, [lambda sg, n=lay.n: np.zeros((len(sg), n)) for lay in coll.layout], [lam]
    )
    for _ in range(20):
        r, jnz = ev(u)
        J = csc_array((np.ravel(jnz), np.asarray(rows), np.asarray(colind)), shape=(nr, nc))
        du = spsolve(vstack([J, fix], format="csc"), -np.concatenate([np.ravel(r), [0.0]]))
        u += du
        if np.max(np.abs(du)) < 1e-14:
            break
    exact, sig = _bratu_exact(lam), np.linspace(0.0, 1.0, 2001)
    true = max(
        np.abs(coll.evaluate(u, mesh, si, sig) - exact(x0 + ln * sig)).max()
        for si, x0, ln in ((0, 0.0, 0.4), (2, 0.4, 0.6))
    )
    true = max(true, np.abs(coll.evaluate(u, mesh, 1, sig)[:, 0] - 0.5 * sig).max())
    return coll.error_estimate(u, mesh), true


@pytest.mark.parametrize("ncol", [3, 4])
def test_error_estimate_follows_the_true_error(prob, ncol):
    """Against the closed-form Bratu solution (not the estimate's formula restated): the
    estimate bounds the largest error inside the intervals, by a steady factor (measured
    3.9-4.2 for NCOL = 3, 4.6-5.3 for NCOL = 4, every case below), both converge as
    h^(NCOL+1), and the estimate follows the segment whose error is largest: one interval of
    half a segment, in a (length 0.4) or in c (0.6), moves the largest error there."""
    uniform = [np.linspace(0.0, 1.0, n + 1) for n in (6, 12, 24)]
    est, true = np.array([_solved(prob, ncol, [g, g, g]) for g in uniform]).T
    # measured orders 4.00, 4.00 (NCOL 3) and 5.00, 5.00 (NCOL 4) for both: 0.05
    assert np.all(np.abs(np.log2(est[:-1] / est[1:]) - (ncol + 1)) < 0.05), est
    assert np.all(np.abs(np.log2(true[:-1] / true[1:]) - (ncol + 1)) < 0.05), true
    ratios = list(est / true)
    coarse = np.r_[0.0, np.linspace(0.5, 1.0, 6)]  # 6 intervals, the first of half the segment
    g = uniform[0]
    for meshes in ([coarse, g, g], [g, g, coarse]):
        e, t = _solved(prob, ncol, meshes)
        assert e > 10 * est[0]  # the coarse interval dominates (measured 14-230x)
        ratios.append(e / t)
    assert min(ratios) > 1.0 and max(ratios) < 6.0, ratios


def test_mesh_density_matches_the_numpy_jumps(coll):
    rng = np.random.default_rng(3)
    u, mesh = rng.normal(size=coll.size), _mesh(rng, 6, 3)
    dens = coll._error_terms(u, mesh)[1]
    for si in range(3):
        d, _ = _higher_derivative(coll, u, mesh, si)
        # the Euclidean norm over the states (rotation invariant), to the power 1/(m+1):
        # measured <= 2.2e-16 relative (three random points and meshes)
        np.testing.assert_allclose(
            dens[si], np.linalg.norm(d, axis=1) ** (1 / (coll.ncol + 1)), rtol=2e-15, atol=0
        )


def test_weights_and_remesh(coll):
    rng = np.random.default_rng(2)
    mesh, other = _mesh(rng, 6, 3), _mesh(rng, 6, 3)
    w = coll.norm_weights(mesh, np.array([2.0]))
    for lay in coll.layout:  # Gauss weights of each state integrate dσ over [0, 1]
        ws = w[lay.stage_slice].reshape(-1, lay.n)
        # 18 positive terms summed: measured error <= 2.2e-16 (4.4e-16 on other meshes)
        np.testing.assert_allclose(ws.sum(axis=0), 1.0, rtol=5e-15, atol=0)
    assert w[-1] == 2.0

    def cubic(s, n):  # degree NCOL: represented exactly on any mesh
        return np.outer(s**3 - 2 * s + 1, np.arange(1, n + 1))

    fns = [lambda s, n=lay.n: cubic(s, n) for lay in coll.layout]
    u = coll.from_function(mesh, fns, [0.3])
    (moved,) = coll.remesh([u], mesh, other)
    # values <= 2: measured 5.5e-16 here, <= 1.2e-15 on five other random mesh pairs
    np.testing.assert_allclose(moved, coll.from_function(other, fns, [0.3]), rtol=0, atol=2e-14)
