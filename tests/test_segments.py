"""Per-segment discretisation: every segment its own NTST and mesh, condensation of interval
blocks of different sizes, and the transfer of a point between discretisations."""

import casadi as ca
import numpy as np
import pytest

from rodcont.bvp import BVP, ProblemError
from rodcont.collocation import Collocation, Evaluator, transfer
from rodcont.condensation import BatchedBlocks, CondensedBordered, LapackBlocks
from rodcont.config import ConfigError, validate
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import make_corrector
from rodcont.linalg import BorderedMatrix
from rodcont.problems import bratu
from rodcont.runner import initial_guess
from rodcont.solvers import bordered_solver

LSTAR = bratu.fold_lambda()


def _bratu_split(cut: float) -> BVP:
    """Bratu on [0, 1] as two segments [0, cut] and [cut, 1] glued by continuity."""
    prob = BVP("bratu2", parameters={"lambda": 0.0})
    for name, ell in (("left", cut), ("right", 1.0 - cut)):
        prob.add_segment(
            name,
            ["u", "v"],
            lambda s, x, p: [x["v"], -p["lambda"] * ca.exp(x["u"])],
            length=ell,
            guess=lambda s, p: np.zeros((len(s), 2)),
        )
    prob.add_conditions("dirichlet", lambda a, b, p: [a["left", "u"], b["right", "u"]])
    prob.glue("left", "right")
    return prob


def _fold(prob, ntst, ncol, mesh=None):
    coll = Collocation(prob, ntst, ncol, ["lambda"])
    cont = Continuer(
        coll,
        make_corrector("newton", 1e-10, 8),
        Settings("lambda", ds=0.1, ds_max=0.5, max_steps=60, adapt_every=0),
        prob.parameters,
        mesh=mesh,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    folds = [p for p in br.special if p.type == "LP"]
    assert len(folds) == 1, [p.label for p in br.special]
    return folds[0].params["lambda"]


def test_mixed_ntst_is_the_one_segment_discretisation_on_the_joined_mesh():
    """Segments [0, 0.3] at NTST 3 and [0.3, 1] at NTST 9 span the same piecewise
    polynomials as one segment at NTST 12 on the joined mesh: the same fold (measured
    difference 1.8e-15), close to the closed form λ* (error 5.3e-8 at NCOL 3)."""
    two = _fold(_bratu_split(0.3), {"left": 3, "right": 9}, 3)
    joined = np.concatenate([np.linspace(0, 0.3, 4), np.linspace(0.3, 1, 10)[1:]])
    one = _fold(bratu.build(), 12, 3, mesh=joined)
    assert abs(two - one) < 2e-14
    assert abs(two - LSTAR) < 5e-7


def test_ntst_forms_and_layout():
    prob = _bratu_split(0.5)
    prob.segments[1].ntst = 7  # the segment's own default
    for spec, want in ((5, (5, 5)), ({"left": 4}, (4, 7)), ([2, 3], (2, 3)), (None, None)):
        if want is None:
            with pytest.raises(ProblemError, match="no NTST for segment 'left'"):
                Collocation(prob, spec, 3, ["lambda"])
            continue
        coll = Collocation(prob, spec, 3, ["lambda"])
        assert coll.ntsts == want
        assert coll.ntst == (want[0] if want[0] == want[1] else want)
        assert coll.size == sum(2 * (n + 1) + 2 * 3 * n for n in want) + 1
        mesh = coll.uniform_mesh()
        assert len(mesh) == sum(n + 1 for n in want)
        for si, n in enumerate(want):
            np.testing.assert_array_equal(coll.segment_mesh(mesh, si), np.linspace(0, 1, n + 1))
            xm, Xs = coll.unpack(np.arange(coll.size, dtype=float), si)
            assert xm.shape == (n + 1, 2) and Xs.shape == (n, 3, 2)
            assert len(coll.node_positions(si, 1)) == n * 4 + 1
    for bad, msg in (
        ({"middle": 3}, "unknown segment"),
        ({"left": 0}, r"\['left'\]"),
        ([3], "1 values for 2 segments"),
        ("10", "must be an integer"),
    ):
        with pytest.raises(ProblemError, match=msg):
            Collocation(prob, bad, 3, ["lambda"])
    with pytest.raises(ProblemError, match="ntst must be an integer"):
        BVP("x").add_segment("s", ["u"], lambda s, x, p: [0 * x["u"]], ntst=0)


def test_config_accepts_ntst_per_segment():
    base = {"problem": "bratu", "continuation": {"parameter": "lambda"}}
    cfg = validate({**base, "discretization": {"ntst": {"left": 4, "right": 9}}})
    assert cfg["discretization"]["ntst"] == {"left": 4, "right": 9}
    with pytest.raises(ConfigError, match=r"discretization\.ntst\.right must be an integer"):
        validate({**base, "discretization": {"ntst": {"left": 4, "right": 0}}})


def test_yaml_run_with_ntst_per_segment(tmp_path):
    """A shipped config with ``discretization.ntst`` as a mapping runs end to end (NTST 12
    on Bratu's one segment): its fold within 2e-10 of the closed form (measured 2.1e-11)."""
    import json
    from pathlib import Path

    from rodcont import config, runner

    cfg = config.load(Path(__file__).parent.parent / "configs" / "bratu.yaml")
    cfg["discretization"]["ntst"] = {"bratu": 12}
    cfg["output"]["plot"] = False
    runner.run(cfg, tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    lp = [p for p in summary["special_points"] if p["type"] == "LP"]
    assert len(lp) == 1 and abs(lp[0]["parameters"]["lambda"] - LSTAR) < 2e-10
    cfg["discretization"]["ntst"] = {"nowhere": 12}
    with pytest.raises(ProblemError, match="unknown segment"):
        runner.run(cfg, tmp_path / "bad")


def _interp_reference(coll, u, mesh, si):
    """The m-th derivative jumps of segment ``si`` in numpy (as tests/test_collocation_cache)
    giving AUTO's density, and the equidistributed mesh from it."""
    sg = coll.segment_mesh(mesh, si)
    h = np.diff(sg)
    dm = np.einsum("i,jin->jn", coll.basis.Dm, u[coll._coeffs[si]]) / h[:, None] ** coll.ncol
    dd = 2 * np.abs(dm[1:] - dm[:-1]) / (h[:-1] + h[1:])[:, None]
    d = np.concatenate([dd[:1], 0.5 * (dd[:-1] + dd[1:]), dd[-1:]])
    phi = np.linalg.norm(d, axis=1) ** (1 / (coll.ncol + 1))
    phi = np.maximum(phi, 0.1 * (phi * h).sum())
    cum = np.concatenate([[0], np.cumsum(phi * h)])
    return np.interp(np.linspace(0, cum[-1], len(sg)), cum, sg)


def test_adaptation_and_remesh_per_segment():
    """Each segment equidistributes with its own NTST (against numpy), and the remesh of a
    piecewise cubic is exact on other meshes of either segment (both measured 4e-16)."""
    prob = _bratu_split(0.4)
    coll = Collocation(prob, {"left": 5, "right": 11}, 3, ["lambda"])
    rng = np.random.default_rng(1)
    mesh = np.concatenate([np.r_[0, np.sort(rng.uniform(size=n - 1)), 1] for n in coll.ntsts])
    u = rng.standard_normal(coll.size)
    new = coll.adapted_mesh(u, mesh)
    for si in range(2):
        np.testing.assert_allclose(
            coll.segment_mesh(new, si), _interp_reference(coll, u, mesh, si), rtol=0, atol=5e-15
        )

    def cubic(s):
        return np.column_stack([1 + s - 2 * s**3, s**2])

    v = coll.from_function(mesh, [cubic, cubic], [0.3])
    (moved,) = coll.remesh([v], mesh, new)
    np.testing.assert_allclose(
        moved, coll.from_function(new, [cubic, cubic], [0.3]), rtol=0, atol=5e-15
    )


def _chain(n_a: int, n_b: int) -> BVP:
    """Two segments with n_a and n_b states: x_i' = x_{i+1}, the last x' = −λ e^{x_0}
    (a chain of integrators; the first four states glued across)."""
    prob = BVP("chain", parameters={"lambda": 0.5})

    def rhs(names):
        return lambda s, x, p: [x[k] for k in names[1:]] + [-p["lambda"] * ca.exp(x[names[0]])]

    a = [f"x{i}" for i in range(n_a)]
    b = [f"x{i}" for i in range(n_b)]
    prob.add_segment("a", a, rhs(a), length=0.4, guess=lambda s, p: np.zeros((len(s), n_a)))
    prob.add_segment("b", b, rhs(b), length=0.6, guess=lambda s, p: np.zeros((len(s), n_b)))
    n_glue = min(n_a, n_b)
    n_left = n_a // 2
    prob.add_conditions("left", lambda x0, x1, p: [x0["a", k] for k in a[:n_left]])
    prob.glue("a", "b", b[:n_glue])
    prob.add_conditions(
        "right", lambda x0, x1, p: [x1["b", k] for k in b[: n_a + n_b - n_left - n_glue]]
    )
    return prob


@pytest.mark.parametrize("ntst", [6, {"a": 4, "b": 9}])
def test_condensation_of_blocks_of_different_sizes(ntst):
    """4 and 7 states at NCOL 4: blocks of 16 rows (batched solver) and 28 (LAPACK loop),
    condensed without the sparse-LU fallback; solves, transposed solves, several right-hand
    sides and sign/log|det| against numpy on the assembled matrix."""
    prob = _chain(4, 7)
    coll = Collocation(prob, ntst, 4, ["lambda"])
    assert not isinstance(bordered_solver(coll), BorderedMatrix)  # the fallback before
    ev = Evaluator(coll, coll.param_vector(prob.parameters), coll.uniform_mesh())
    rng = np.random.default_rng(5)
    _, jnz = ev(0.3 * rng.standard_normal(coll.size))
    jnz = jnz.copy()
    border = rng.standard_normal(coll.size)
    rows, colind, (nr, nc) = coll.jac_sparsity
    M = np.zeros((nc, nc))
    M[np.asarray(rows), np.repeat(np.arange(nc), np.diff(colind))] = jnz
    M[-1] = border
    solver = CondensedBordered(coll.jac_sparsity, _blocks(coll), coll.chain_blocks())
    assert sorted(g.q for g in solver.groups) == [16, 28]
    b = rng.standard_normal(coll.size)
    f = solver.factor(jnz, border, b)
    assert {type(x) for x in f.blocks} == {BatchedBlocks, LapackBlocks}
    tol = 1e-14 * np.linalg.cond(M)
    x = np.linalg.solve(M, b)
    assert np.max(np.abs(f.presolved - x)) <= tol * np.max(np.abs(x))
    for tr in (False, True):
        x = np.linalg.solve(M.T if tr else M, b)
        assert np.max(np.abs(f.solve(b, transpose=tr) - x)) <= tol * np.max(np.abs(x))
        B = rng.standard_normal((coll.size, 3))
        X = np.linalg.solve(M.T if tr else M, B)
        assert np.max(np.abs(f.solve(B, transpose=tr) - X)) <= tol * np.max(np.abs(X))
    only_border = np.zeros(coll.size)
    only_border[-1] = 1.0  # the tangent's right-hand side: no collocation rows
    x = np.linalg.solve(M, only_border)
    assert np.max(np.abs(f.solve(only_border) - x)) <= tol * np.max(np.abs(x))
    sign, logdet = f.slogdet()
    ref_sign, ref_logdet = np.linalg.slogdet(M)
    assert sign == ref_sign
    assert abs(logdet - ref_logdet) <= 1e-9 * max(1.0, abs(ref_logdet))


def _blocks(coll):
    from rodcont.condensation import collocation_blocks

    return collocation_blocks(coll)


def test_compiled_evaluation_with_mixed_ntst():
    """The generated-C residual and Jacobian of a mixed discretisation (4 and 7 states, NTST
    4 and 9) are checked against the virtual machine when built; it must be used."""
    prob = _chain(4, 7)
    coll = Collocation(prob, {"a": 4, "b": 9}, 3, ["lambda"], compiled=True)
    assert coll.compiled


def test_transfer_between_discretisations():
    """A piecewise cubic is carried exactly onto other NTSTs and meshes, also onto a segment
    split in two (sources given as parts of the old segment); states and free parameters
    are matched by name, new ones start at 0 or their given value (measured 4e-16)."""
    old_p = _bratu_split(0.5)
    old_p.add_parameter("mu", 2.0)
    old = Collocation(old_p, {"left": 4, "right": 6}, 3, ["lambda"])
    rng = np.random.default_rng(3)
    om = np.concatenate([np.r_[0, np.sort(rng.uniform(size=n - 1)), 1] for n in old.ntsts])

    def left(s):  # σ of the left segment
        return np.column_stack([s**3 - s, 2 * s])

    def right(s):
        return np.column_stack([1 - s**2, s**3])

    u = old.from_function(om, [left, right], [1.25])
    # same discretisation: the point itself
    np.testing.assert_allclose(transfer(u, old, om, old, om), u, rtol=0, atol=1e-15)
    new_p = BVP("new", parameters={"lambda": 0.0, "mu": 0.0, "N": 0.0})
    f = lambda s, x, p: [x["v"], x["u"]]  # noqa: E731
    new_p.add_segment("left", ["u", "v"], f)
    new_p.add_segment("r1", ["u", "v", "w"], lambda s, x, p: [x["v"], x["u"], x["w"]])
    new_p.add_segment("r2", ["v", "u"], lambda s, x, p: [x["u"], x["v"]])
    new_p.add_conditions(
        "bc",
        lambda a, b, p: [
            a["left", "u"],
            a["left", "v"],
            a["r1", "u"],
            a["r1", "v"],
            a["r1", "w"],
            a["r2", "u"],
            a["r2", "v"],
            b["left", "u"] - p["mu"],
            b["r1", "w"] - p["N"],
        ],
    )
    new = Collocation(new_p, {"left": 7, "r1": 3, "r2": 5}, 3, ["lambda", "mu", "N"])
    rng = np.random.default_rng(4)
    nm = np.concatenate([np.r_[0, np.sort(rng.uniform(size=n - 1)), 1] for n in new.ntsts])
    got = transfer(
        u,
        old,
        om,
        new,
        nm,
        sources={"r1": ("right", 0.0, 0.3), "r2": ("right", 0.3, 1.0)},
        params={"N": 7.0},
    )
    cut = 0.3
    want = new.from_function(
        nm,
        [
            left,
            lambda s: np.column_stack([right(cut * s), np.zeros(len(s))]),
            lambda s: right(cut + (1 - cut) * s)[:, ::-1],
        ],
        [1.25, 0.0, 7.0],
    )
    np.testing.assert_allclose(got, want, rtol=0, atol=5e-15)
    assert new.free_values(got) == {"lambda": 1.25, "mu": 0.0, "N": 7.0}  # mu: bvp default
    with pytest.raises(ProblemError, match="not in"):
        transfer(u, old, om, new, nm, sources={"r1": "nowhere"})


def test_transfer_reconverges_a_point_on_a_finer_discretisation():
    """A point of the lower Bratu branch on NTST (3, 9) carried to (8, 16): the correction at
    fixed λ converges in 2 iterations, onto the closed form (measured 7.6e-13)."""
    from scipy.optimize import brentq

    prob = _bratu_split(0.3)
    coll = Collocation(prob, {"left": 3, "right": 9}, 3, ["lambda"])
    cont = Continuer(
        coll,
        make_corrector("newton", 1e-10, 8),
        Settings("lambda", ds=0.1, ds_max=0.5, max_steps=6, adapt_every=0),
        prob.parameters,
    )
    pt = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh))).points[-1]
    lam = pt.params["lambda"]
    assert 1.0 < lam < LSTAR
    fine = Collocation(prob, {"left": 8, "right": 16}, 3, ["lambda"])
    cont2 = Continuer(
        fine,
        make_corrector("newton", 1e-12, 8),
        Settings("lambda", ds=0.1),
        {**prob.parameters, "lambda": lam},
    )
    start = cont2.start(transfer(pt.u, coll, pt.mesh, fine, cont2.mesh))
    assert start.iterations <= 3
    theta = brentq(lambda t: bratu.lambda_of_theta(t) - lam, 1e-6, bratu.fold_theta())
    sol = cont2.solution(start)
    x = np.concatenate(
        [0.3 * fine.segment_mesh(cont2.mesh, 0), 0.3 + 0.7 * fine.segment_mesh(cont2.mesh, 1)]
    )
    u = np.concatenate([sol.nodes("u", "left")[::4], sol.nodes("u", "right")[::4]])
    assert np.max(np.abs(u - bratu.exact_solution(theta, x))) < 1e-11


# -- algebraic unknowns ---------------------------------------------------------------------
def _bratu_algebraic() -> BVP:
    """Bratu with the curvature as an algebraic unknown: u' = v, v' = z, 0 = z + λ e^u."""
    prob = BVP("bratu_alg", parameters={"lambda": 0.0})
    prob.add_segment(
        "s",
        ["u", "v"],
        lambda s, x, p: [x["v"], x["z"], x["z"] + p["lambda"] * ca.exp(x["u"])],
        guess=lambda s, p: np.zeros((len(s), 2)),
        algebraic=["z"],
    )
    prob.add_conditions("dirichlet", lambda a, b, p: [a["u"], b["u"]])
    return prob


def test_algebraic_unknown_gives_the_same_fold():
    """Eliminating Z_k = −λ e^{U_k} at every Gauss point gives plain Bratu's collocation
    equations: the same fold on a fixed mesh (measured 9e-16), and λ* of the closed form.
    With mesh adaptation (z is in the arclength norm, so the points differ) the fold stays
    within the discretisation error (measured 4.0e-11)."""
    alg = _fold(_bratu_algebraic(), 10, 4)
    plain = _fold(bratu.build(), 10, 4)
    assert abs(alg - plain) < 1e-14
    assert abs(alg - LSTAR) < 2e-9  # measured 1.9e-10
    prob = _bratu_algebraic()
    coll = Collocation(prob, 10, 4, ["lambda"], compiled=True)
    assert coll.compiled  # the generated C agrees with the virtual machine
    cont = Continuer(
        coll,
        make_corrector("newton", 1e-10, 8),
        Settings("lambda", ds=0.1, ds_max=0.5, max_steps=60, adapt_every=3),
        prob.parameters,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    lp = next(p for p in br.special if p.type == "LP")
    assert abs(lp.params["lambda"] - LSTAR) < 4e-10
    # z at the Gauss points is −λ e^u there (the algebraic equation; measured 1.8e-15)
    z = coll.algebraic_values(lp.u, 0)[:, :, 0]
    _, Xs = coll.unpack(lp.u, 0)
    np.testing.assert_allclose(z, -lp.params["lambda"] * np.exp(Xs[:, :, 0]), rtol=0, atol=2e-14)


def test_algebraic_layout_condensation_remesh_and_transfer():
    """Layout, condensation against numpy, and exact moves of polynomials (measured ≤ 2e-15)."""
    prob = _bratu_algebraic()
    coll = Collocation(prob, 6, 3, ["lambda"])
    lay = coll.layout[0]
    assert (lay.n, lay.nz, lay.stride) == (2, 1, 3)
    assert coll.size == 2 * 7 + 3 * 3 * 6 + 1
    # the interval blocks hold the algebraic unknowns: condensed like the states
    ev = Evaluator(coll, coll.param_vector(prob.parameters), coll.uniform_mesh())
    rng = np.random.default_rng(2)
    _, jnz = ev(0.3 * rng.standard_normal(coll.size))
    border = rng.standard_normal(coll.size)
    rows, colind, (nr, nc) = coll.jac_sparsity
    M = np.zeros((nc, nc))
    M[np.asarray(rows), np.repeat(np.arange(nc), np.diff(colind))] = jnz
    M[-1] = border
    f = CondensedBordered(coll.jac_sparsity, _blocks(coll), coll.chain_blocks()).factor(
        jnz.copy(), border
    )
    assert [g.q for g in f.st.groups] == [9]
    b = rng.standard_normal(nc)
    x = np.linalg.solve(M, b)
    assert np.max(np.abs(f.solve(b) - x)) <= 1e-14 * np.linalg.cond(M) * np.max(np.abs(x))
    assert f.slogdet()[0] == np.linalg.slogdet(M)[0]
    # polynomials of degree ≤ m (states) and ≤ m − 1 (algebraic) move exactly between meshes

    def poly(s):
        return np.column_stack([1 + s - 2 * s**3, s**2, 3 - s + 4 * s**2])

    mesh = np.r_[0, np.sort(rng.uniform(size=5)), 1]
    other = np.r_[0, np.sort(rng.uniform(size=5)), 1]
    u = coll.from_function(mesh, [poly], [0.7])
    np.testing.assert_array_equal(
        coll.algebraic_values(u, 0)[:, :, 0],
        poly(coll.stage_sigma(mesh).ravel())[:, 2].reshape(6, 3),
    )
    (moved,) = coll.remesh([u], mesh, other)
    np.testing.assert_allclose(moved, coll.from_function(other, [poly], [0.7]), rtol=0, atol=2e-14)
    np.testing.assert_allclose(
        coll.evaluate_algebraic(u, mesh, 0, [0.123, 0.9])[:, 0],
        poly(np.array([0.123, 0.9]))[:, 2],
        rtol=0,
        atol=2e-14,
    )
    fine = Collocation(prob, 11, 3, ["lambda"])
    fm = fine.uniform_mesh()
    np.testing.assert_allclose(
        transfer(u, coll, mesh, fine, fm), fine.from_function(fm, [poly], [0.7]), rtol=0, atol=2e-14
    )
    # into a problem without the algebraic unknown: states only
    pp = BVP("plain", parameters={"lambda": 0.0})
    pp.add_segment("s", ["u", "v"], lambda s, x, p: [x["v"], -p["lambda"] * ca.exp(x["u"])])
    pp.add_conditions("dirichlet", lambda a, b, p: [a["u"], b["u"]])
    plain = Collocation(pp, 4, 3, ["lambda"])
    pm = plain.uniform_mesh()
    np.testing.assert_allclose(
        transfer(u, coll, mesh, plain, pm),
        plain.from_function(pm, [lambda s: poly(s)[:, :2]], [0.7]),
        rtol=0,
        atol=2e-14,
    )
    # σ of every unknown: the states' mesh and stage nodes, the algebraic unknowns' stages
    sig = coll.unknown_sigma(mesh)
    np.testing.assert_array_equal(
        sig[coll.node_positions(0, 1)],
        np.sort(np.concatenate([mesh, coll.stage_sigma(mesh).ravel()])),
    )
    np.testing.assert_array_equal(
        sig[lay.stage_slice][lay.n :: lay.stride], coll.stage_sigma(mesh).ravel()
    )
    with pytest.raises(ProblemError, match="1 algebraic residuals"):
        bad = BVP("bad", parameters={"lambda": 0.0})
        bad.add_segment("s", ["u"], lambda s, x, p: [x["z"]], algebraic=["z"])
        bad.add_conditions("bc", lambda a, b, p: [a["u"]])
        Collocation(bad, 3, 2, ["lambda"])


def test_two_segment_rod_with_different_ntst_finds_the_linear_stability_branch_point():
    """The full isotropic rod (segments left, right) at NTST 6 + 12: its first branch point
    at the linear-stability value (F = 10, K3 = 1.5; measured 2.7e-10, tolerance as in
    tests/test_rod_scenes.py)."""
    import math

    from rodcont.rod import scenes
    from rodcont.rod.stability import critical_turns

    nc = critical_turns(10.0, 1.0, 1.5, 1.0)
    prob = scenes.twisted_rod(
        rod={"twist_stiffness": 1.5, "formulation": "full"}, load={"tension": 10.0}
    )
    prob.parameters["turns"] = nc - 0.03
    coll = Collocation(prob, {"left": 6, "right": 12}, 4, ["turns"] + prob.free)
    ds = 0.01 * math.sqrt((2 * math.pi * 1.5) ** 2 + 2.0)
    cont = Continuer(
        coll,
        make_corrector("newton", 1e-10, 8),
        Settings("turns", ds=ds, ds_max=ds, max_steps=40, bounds={"turns": (0.0, nc + 0.05)}),
        prob.parameters,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    bps = [p for p in br.special if p.type == "BP"]
    assert len(bps) == 1
    assert abs(bps[0].params["turns"] - nc) <= 1e-7
