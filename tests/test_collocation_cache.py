"""The cached, batched numeric helpers of Collocation: independent of the call history, right
for segments of different sizes (a size group that is not consecutive)."""

import casadi as ca
import numpy as np
import pytest

from rodcont.bvp import BVP
from rodcont.collocation import Collocation


def _sizes_2_1_2() -> BVP:
    p = BVP("sizes", parameters={"lambda": 0.5})

    def bratu(s, x, q):
        return [x["v"], -q["lambda"] * ca.exp(x["u"])]

    p.add_segment("a", ["u", "v"], bratu, length=0.4)
    p.add_segment("b", ["w"], lambda s, x, q: [x["w"] * 0 + 1.0], length=0.5)
    p.add_segment("c", ["u", "v"], bratu, length=0.6)
    p.add_conditions("bc", lambda a, b, q: [a["a", "u"], b["c", "u"], a["b", "w"],
                                            b["a", "u"] - a["c", "u"], b["a", "v"] - a["c", "v"]])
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
    return np.concatenate([np.r_[0.0, np.sort(rng.uniform(size=ntst - 1)), 1.0]
                           for _ in range(nseg)])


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


def test_error_estimate_is_the_largest_over_segments(coll):
    rng = np.random.default_rng(1)
    u, mesh = rng.normal(size=coll.size), _mesh(rng, 6, 3)
    per_segment = []
    for si in range(3):
        d, h = _higher_derivative(coll, u, mesh, si)
        per_segment.append(np.max(coll.basis.err_const * h[:, None] ** 4 * d))
    # the compiled estimate against the numpy arithmetic of the jumps (same formula, other
    # summation order: rounding only)
    assert coll.error_estimate(u, mesh) == pytest.approx(max(per_segment), rel=1e-13)


def test_mesh_density_matches_the_numpy_jumps(coll):
    rng = np.random.default_rng(3)
    u, mesh = rng.normal(size=coll.size), _mesh(rng, 6, 3)
    dens = coll._error_terms(u, mesh)[1]
    for si in range(3):
        d, _ = _higher_derivative(coll, u, mesh, si)
        # the Euclidean norm over the states (rotation invariant), to the power 1/(m+1)
        np.testing.assert_allclose(dens[si], np.linalg.norm(d, axis=1) ** (1 / (coll.ncol + 1)),
                                   rtol=1e-13)


def test_weights_and_remesh(coll):
    rng = np.random.default_rng(2)
    mesh, other = _mesh(rng, 6, 3), _mesh(rng, 6, 3)
    w = coll.norm_weights(mesh, np.array([2.0]))
    for lay in coll.layout:  # Gauss weights of each state integrate dσ over [0, 1]
        ws = w[lay.stage_slice].reshape(-1, lay.n)
        # 18 positive terms summed: measured error <= 2.2e-16 (4.4e-16 on other meshes)
        np.testing.assert_allclose(ws.sum(axis=0), 1.0, rtol=1e-14, atol=0)
    assert w[-1] == 2.0

    def cubic(s, n):  # degree NCOL: represented exactly on any mesh
        return np.outer(s**3 - 2 * s + 1, np.arange(1, n + 1))

    fns = [lambda s, n=lay.n: cubic(s, n) for lay in coll.layout]
    u = coll.from_function(mesh, fns, [0.3])
    (moved,) = coll.remesh([u], mesh, other)
    # values <= 2: measured 5.5e-16 here, <= 1.2e-15 on five other random mesh pairs
    np.testing.assert_allclose(moved, coll.from_function(other, fns, [0.3]), rtol=0, atol=2e-14)
