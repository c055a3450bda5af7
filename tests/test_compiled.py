"""Compiled evaluation (generated C of the interval-mapped residual and Jacobian): the same
numbers as CasADi's virtual machine, the same branches, and a clean fallback."""

import logging
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rodcont.collocation import Collocation, Evaluator
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import make_corrector
from rodcont.problems import bratu, elastica
from rodcont.rod import scenes
from rodcont.runner import initial_guess

needs_cc = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler"
)

PROBLEMS = {  # one segment; conditions + free parameter; integrals + free parameters; two
    # segments with an integral on one of them
    "bratu": (lambda: bratu.build(), ["lambda"]),
    "elastica": (lambda: elastica.build(), ["P", "Q"]),
    "rod_half": (
        lambda: scenes.twisted_rod(rod={"twist_stiffness": 1.5}, load={"tension": 10.0}),
        None,
    ),
    "rod_full2": (
        lambda: scenes.twisted_rod(
            rod={"twist_stiffness": 1.5, "formulation": "full"}, load={"tension": 10.0}
        ),
        None,
    ),
}


@needs_cc
@pytest.mark.parametrize("name", list(PROBLEMS))
def test_compiled_equals_the_virtual_machine(name):
    make, free = PROBLEMS[name]
    prob = make()
    free = free or ["turns"] + prob.free
    coll = Collocation(prob, 12, 4, free, compiled=True)
    assert coll.compiled
    rng = np.random.default_rng(3)
    u = rng.standard_normal(coll.size)
    p = coll.param_vector(prob.parameters) + 0.1
    mesh = np.tile(np.sort(np.concatenate([[0.0, 1.0], rng.random(11)])), len(prob.segments))
    F0, J0 = (np.array(a) for a in Evaluator(Collocation(prob, 12, 4, free), p, mesh)(u))
    F1, J1 = Evaluator(coll, p, mesh)(u)
    # the same operations per entry but in other orders (integral rows: per-interval partials
    # summed): measured <= 5e-20 relative to the largest entry. Not tightened to that: another
    # C compiler or flags (FMA contraction) may differ from the virtual machine by an ulp per
    # operation, ~1e-16 relative to the entries
    assert np.abs(F1 - F0).max() <= 1e-14 * (1 + np.abs(F0).max())
    assert np.abs(J1 - J0).max() <= 1e-14 * (1 + np.abs(J0).max())


@needs_cc
def test_compiled_branch_equals_the_virtual_machines():
    # the elastica's branch points located by both evaluations agree to their location noise
    # (measured: equal to the last bit here; 1e-11 allows the ulp-level differences of another
    # compiler, amplified by locating a near-singular point: <= 5e-12 between chord and Newton
    # at tol = 1e-8, test_chord)
    out = []
    for compiled in (False, True):
        prob = elastica.build()
        coll = Collocation(prob, 12, 4, ["P", "Q"], compiled=compiled)
        cont = Continuer(
            coll,
            make_corrector("newton", 1e-8, 8),
            Settings("P", ds=1.0, ds_max=5.0, max_steps=60, bounds={"P": (-1, 90)}),
            prob.parameters,
        )
        br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
        out.append([p.params["P"] for p in br.special if p.type == "BP"])
    assert len(out[0]) >= 2 and len(out[0]) == len(out[1])
    assert np.abs(np.subtract(*out)).max() < 1e-11


def test_without_a_compiler_the_virtual_machine_is_used(monkeypatch, tmp_path, caplog):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("RODCONT_CACHE", str(tmp_path / "cache"))  # nothing cached yet
    with caplog.at_level(logging.WARNING):
        coll = Collocation(bratu.build(), 10, 4, ["lambda"], compiled=True)
    assert not coll.compiled and coll.evaluation is coll.residual_jacobian
    assert "virtual machine" in caplog.text


@needs_cc
def test_compiled_rod_monitors_equal_the_virtual_machines():
    from rodcont.rod.kernel import kernel

    prob = scenes.twisted_rod(
        rod={"twist_stiffness": 1.5, "bending_stiffness_2": 1.02}, load={"tension": 10.0}
    )
    free = ["turns"] + prob.free
    kc, kv = (kernel(Collocation(prob, 12, 4, free, compiled=c)) for c in (True, False))
    assert kc.compiled and not kv.compiled
    rng = np.random.default_rng(5)
    u = rng.standard_normal(kc.coll.size)
    mesh = np.sort(np.concatenate([[0.0, 1.0], rng.random(11)]))
    a, b = (
        k(u, mesh, 1.0, np.array([1.0, 1.02, 1.5]), np.array([0.1, -0.2, 10.0])) for k in (kc, kv)
    )
    # the same expressions, evaluated by generated C and by the virtual machine: measured
    # equal to the last bit (the tolerance allows another compiler's ulp-level differences)
    for name in ("R", "t", "q", "M", "fuller_den", "hamiltonian"):
        assert np.abs(getattr(a, name) - getattr(b, name)).max() <= 1e-13, name
    for name in ("twist", "energy", "fuller"):
        assert abs(getattr(a, name) - getattr(b, name)) <= 1e-13 * (1 + abs(getattr(b, name)))


@needs_cc
def test_a_damaged_cached_library_is_rebuilt(monkeypatch, tmp_path):
    monkeypatch.setenv("RODCONT_CACHE", str(tmp_path))
    first = Collocation(bratu.build(), 8, 3, ["lambda"], compiled=True)
    assert first.compiled
    (lib,) = tmp_path.glob("*.so")
    lib.unlink()  # a new file (the loaded one stays mapped): as another process would leave it
    lib.write_bytes(b"not a shared library")
    # another process (this one has the library loaded under that name already)
    code = (
        "from rodcont.collocation import Collocation; from rodcont.problems import bratu; "
        "print(Collocation(bratu.build(), 8, 3, ['lambda'], compiled=True).compiled)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True" and "compiling it again" in out.stderr
    assert lib.stat().st_size > 100


def test_an_unwritable_cache_falls_back(monkeypatch, tmp_path, caplog):
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache directory should be")
    monkeypatch.setenv("RODCONT_CACHE", str(blocked / "cache"))
    with caplog.at_level(logging.WARNING):
        coll = Collocation(bratu.build(), 8, 3, ["lambda"], compiled=True)
    assert not coll.compiled and "virtual machine" in caplog.text


def _multi():
    """Three segments, lengths depending on parameters, integrals over some segments,
    conditions coupling them, a parameter used nowhere (from a review's probe)."""
    import casadi as ca

    from rodcont.bvp import BVP

    b = BVP("multi")
    for n, v in [("lam", 1.0), ("L", 2.0), ("c", 0.3), ("k", 0.7), ("unused", 0.1)]:
        b.add_parameter(n, v)
    b.add_segment(
        "A",
        ["x", "y"],
        lambda s, x, p: [x["y"], -p["lam"] * ca.sin(x["x"]) + s * p["k"]],
        length=lambda p: p["L"],
    )
    b.add_segment(
        "B",
        ["u", "v", "w"],
        lambda s, x, p: [x["v"], x["w"] * p["c"], -x["u"] + p["lam"]],
        length=1.5,
    )
    b.add_segment(
        "C", ["z"], lambda s, x, p: [p["k"] * x["z"] ** 2], length=lambda p: p["L"] * p["c"]
    )
    b.add_conditions(
        "bc",
        lambda a, e, p: [
            a["x"],
            e["A", "x"] - a["B", "u"] * p["k"],
            a["B", "v"] - e["y"],
            e["B", "w"] ** 2 - p["c"],
            a["z"] - e["u"],
            a["w"] * p["L"],
        ],
    )
    b.add_integral(
        "i1",
        lambda s, x, p: x["y"] ** 2 * p["k"] if "y" in x else x["u"] * p["L"],
        segments=["A", "B"],
    )
    b.add_integral("i2", lambda s, x, p: x["z"] * p["c"] + s if "z" in x else p["L"] * 0.1)
    b.add_integral("i3", lambda s, x, p: x["v"] * p["lam"] * s, segments=["B"])
    return b


@needs_cc
@pytest.mark.parametrize(
    "free", [["lam", "L", "c", "k"], ["c", "unused", "lam", "k"], ["L", "k", "lam", "c"]]
)
def test_compiled_multi_segment_problem(free):
    cc, cv = Collocation(_multi(), 7, 3, free, compiled=True), Collocation(_multi(), 7, 3, free)
    assert cc.compiled
    rng = np.random.default_rng(1)
    for _ in range(3):
        u, p = rng.standard_normal(cc.size), rng.standard_normal(len(cc.param_names))
        mesh = np.tile(np.sort(np.r_[0, 1, rng.random(6)]), 3)
        F0, J0 = (np.array(a) for a in Evaluator(cv, p, mesh)(u))
        F1, J1 = Evaluator(cc, p, mesh)(u)
        # measured: dF = 0, dJ <= 4.4e-16
        assert np.abs(F1 - F0).max() <= 1e-14 * (1 + np.abs(F0).max())
        assert np.abs(J1 - J0).max() <= 1e-14 * (1 + np.abs(J0).max())


def test_check_equal_sees_nan_and_small_entries():
    import casadi as ca

    from rodcont.compiled import check_equal

    x = ca.SX.sym("x", 2)
    ref = ca.Function("r", [x], [ca.vertcat(x[0], 1e-6 * x[1], ca.sqrt(x[0]))])
    assert check_equal(ref, ref, [np.array([4.0, 1.0])]) == 0.0
    off = ca.Function("o", [x], [ca.vertcat(x[0], 1.1e-6 * x[1], ca.sqrt(x[0]))])
    with pytest.raises(RuntimeError, match="differs"):  # 10 % on an entry 1e-6 of the largest
        check_equal(ref, off, [np.array([4.0, 1.0])])
    nan = ca.Function("n", [x], [ca.vertcat(x[0], 1e-6 * x[1], ca.sqrt(x[0]) * np.nan)])
    with pytest.raises(RuntimeError, match="NaN"):
        check_equal(ref, nan, [np.array([4.0, 1.0])])
    # NaN in both at the same place (sqrt of a negative): equal
    assert check_equal(ref, ref, [np.array([-4.0, 1.0])]) == 0.0


def test_rod_kernel_falls_back_when_it_cannot_compile(monkeypatch, caplog):
    from rodcont.rod import kernel as rk

    def fail(fn):
        raise OSError("read-only file system")

    monkeypatch.setattr(rk, "compile_function", fail)
    prob = scenes.twisted_rod(rod={"twist_stiffness": 1.5}, load={"tension": 10.0})
    with caplog.at_level(logging.WARNING):
        coll = Collocation(
            prob, 8, 3, ["turns"] + prob.free, compiled=shutil.which("cc") is not None
        )
    k = rk.kernel(coll)
    assert not k.compiled and k.fn is not None
    if coll.compiled:
        assert "rod monitors not compiled" in caplog.text
