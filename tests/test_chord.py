"""The chord step (``solver.chord``): the second corrector iteration reuses the first one's
factorisation. Points must be as accurate as full Newton's, and the tests taken from the
predicted point's factorisation must never move or lose a special point (a point landing just
past a zero has its approximate test on the wrong side: the zero is then found behind it)."""

from __future__ import annotations

import csv
import logging
import math

import numpy as np
import pytest

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import NewtonCorrector
from rodcont.problems import bratu
from rodcont.results import ResultWriter
from rodcont.rod import scenes
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess


def _counting(bm):
    """Wrap the bordered solver's ``factor`` to count factorisations."""
    calls = []
    factor = bm.factor

    def counted(*a, **k):
        calls.append(1)
        return factor(*a, **k)

    bm.factor = counted
    return calls


def test_chord_step_as_accurate_as_newton_with_one_factorisation_less():
    """One corrector call from the same predicted point and hyperplane (Bratu, steps of 0.5
    and 1.5 from λ ≈ 1): full Newton and the chord variant reach the same point (the polishing
    chord step leaves ~rate² |Δu₂|), in the same number of iterations, the chord one with one
    factorisation fewer."""
    prob = bratu.build()
    coll = Collocation(prob, 10, 4, ["lambda"])
    st = Settings("lambda", ds=0.2, ds_max=0.2, max_steps=5, chord=False)
    cont = Continuer(coll, NewtonCorrector(1e-8, 8), st, prob.parameters)
    B = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh))).points[-1]
    calls = _counting(cont.bm)
    for ds, iterations, tol in ((0.5, 2, 1e-12), (1.5, 3, 1e-14)):
        out = {}
        for chord in (False, True):
            calls.clear()
            res = cont.corr.correct(B.u + ds * B.tangent, B.u, cont.W * B.tangent, ds, chord)
            out[chord] = (res, len(calls))
        (rn, cn), (rc, cc) = out[False], out[True]
        assert rn.converged and rc.converged and rn.iterations == rc.iterations == iterations
        assert (cn, cc) == (iterations, iterations - 1)
        # measured 1.9e-13 (two iterations: the chord's, polished) and 4e-15 (the third a
        # Newton step)
        assert np.max(np.abs(rc.u - rn.u)) <= tol * (1 + np.max(np.abs(rn.u)))
        assert rn.exact and rc.exact == (iterations > 2)  # a Newton step last: fresh factors


def test_branch_point_hidden_by_an_approximate_test_is_found_behind_the_point(tmp_path):
    """Long rod (f L²/K0 = 1000), steps of 0.01 turn from n_c − 0.1: the tenth point lands
    1e-4 turn past the branch point, where the determinant at its predicted point still has the
    old sign. The change is seen at the next step; both ends are re-tested exactly, and the
    zero is located behind the tenth point, where it is inserted (in the branch and in its
    CSV, which stay in arclength order). Without the re-test the branch point was reported
    8e-4 turn off; against the linear stability condition it is found to 1e-7 as with full
    Newton."""
    F, K3 = 1000.0, 1.5
    nc = critical_turns(F, 1.0, K3, 1.0)
    found = {}
    for chord in (False, True):
        prob = scenes.twisted_rod(rod={"twist_stiffness": K3}, load={"tension": F})
        prob.parameters["turns"] = nc - 0.1
        coll = Collocation(prob, 20, 4, ["turns"] + prob.free)
        ds = 0.01 * math.sqrt((2 * math.pi * K3) ** 2 + 2.0)  # 0.01 turn in the arclength norm
        st = Settings("turns", ds=ds, ds_max=ds, max_steps=40, bounds={"turns": (0.0, nc + 0.05)},
                      chord=chord)
        writer = ResultWriter(tmp_path / f"chord{int(chord)}", {})
        cont = Continuer(coll, NewtonCorrector(1e-10, 8), st, prob.parameters, writer)
        br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
        bps = [p for p in br.special if p.type == "BP"]
        assert len(bps) == 1
        found[chord] = (br, bps[0])
        rows = list(csv.DictReader(open(tmp_path / f"chord{int(chord)}" / "branch_1.csv")))
        assert len(rows) == len(br.points)
        s = [float(r["arclength"]) for r in rows]
        assert s == sorted(s) and [r["label"] for r in rows if r["type"] == "BP"] == ["BP1"]
    br, bp = found[True]
    i = br.points.index(bp)
    hider = br.points[i + 1]  # the point whose approximate test hid the zero
    assert hider.params["turns"] - nc == pytest.approx(1e-4, abs=5e-5)
    assert hider.step == bp.step and hider.exact  # located from the step before; re-tested
    for chord in (False, True):
        assert abs(found[chord][1].params["turns"] - nc) <= 1e-7  # measured 4.2e-8 both
    assert abs(bp.params["turns"] - found[False][1].params["turns"]) <= 1e-12


def test_solver_chord_key_reaches_the_settings():
    from rodcont import config
    from rodcont.runner import build_problem, settings_from

    base = {"problem": "bratu", "continuation": {"parameter": "lambda"}}
    for value in (True, False):
        cfg = config.validate({**base, "solver": {"chord": value}})
        assert settings_from(cfg, build_problem(cfg)).chord is value
    assert config.validate(base)["solver"]["chord"] is True  # the default


def test_hidden_zero_behind_an_adapted_point_is_located_on_its_mesh(caplog):
    """As above, with the mesh adapted at the point that hides the zero (step 10): the point
    before it, on the old mesh, is carried onto the new one before the zero is located
    between them (full Newton locates it one step earlier, on the old mesh). Both are within
    1e-7 of the linear stability condition."""
    F, K3 = 1000.0, 1.5
    nc = critical_turns(F, 1.0, K3, 1.0)
    sg = np.linspace(0.0, 1.0, 21)
    graded = sg + 0.004 * np.sin(2 * np.pi * sg)  # a valid mesh, ≠ the uniform one
    found = {}
    for chord in (False, True):
        prob = scenes.twisted_rod(rod={"twist_stiffness": K3}, load={"tension": F})
        prob.parameters["turns"] = nc - 0.1
        coll = Collocation(prob, 20, 4, ["turns"] + prob.free)
        coll.adapted_mesh = lambda u, mesh: graded  # the one adaptation: at step 10
        ds = 0.01 * math.sqrt((2 * math.pi * K3) ** 2 + 2.0)
        st = Settings("turns", ds=ds, ds_max=ds, max_steps=40, adapt_every=10,
                      bounds={"turns": (0.0, nc + 0.05)}, chord=chord)
        cont = Continuer(coll, NewtonCorrector(1e-10, 8), st, prob.parameters)
        caplog.clear()
        with caplog.at_level(logging.DEBUG, logger="rodcont.continuation"):
            br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
        bps = [p for p in br.special if p.type == "BP"]
        assert len(bps) == 1
        # Newton locates it at step 10, before the adaptation; the chord run behind step 10
        assert np.array_equal(bps[0].mesh, graded) == chord
        found[chord] = bps[0].params["turns"]
        hidden = [r for r in caplog.records if "hidden by step 10" in r.getMessage()]
        assert len(hidden) == int(chord)
    for chord in (False, True):
        assert abs(found[chord] - nc) <= 1e-7  # measured 4.20e-8 (Newton), 4.25e-8 (chord)
