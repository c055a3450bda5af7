"""The chord step (``solver.chord``): the second corrector iteration reuses the first one's
factorisation. Points must be as accurate as full Newton's, and the tests taken from the
predicted point's factorisation must never move or lose a special point (a point landing just
past a zero has its approximate test on the wrong side: the zero is then found behind it)."""

from __future__ import annotations

import csv
import json
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from rodcont import config, runner
from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import NewtonCorrector
from rodcont.problems import bratu
from rodcont.results import ResultWriter
from rodcont.rod import scenes
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess

CONFIGS = Path(__file__).parent.parent / "configs"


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


F_LONG, K3_LONG = 1000.0, 1.5
NC_LONG = critical_turns(F_LONG, 1.0, K3_LONG, 1.0)
SG = np.linspace(0.0, 1.0, 21)
GRADED = SG + 0.004 * np.sin(2 * np.pi * SG)  # a valid mesh, ≠ the uniform one


def _long_rod_straight(chord: bool, out=None, graded: bool = False, **settings):
    """The f L²/K0 = 1000 straight rod from n_c − 0.1 in steps of 0.01 turn: its tenth point
    lands 1e-4 turn past the first branch point, where the determinant at the point's
    predicted point still has the old sign. ``graded``: the one mesh adaptation (at step 10)
    moves to a fixed graded mesh."""
    prob = scenes.twisted_rod(rod={"twist_stiffness": K3_LONG}, load={"tension": F_LONG})
    prob.parameters["turns"] = NC_LONG - 0.1
    coll = Collocation(prob, 20, 4, ["turns"] + prob.free)
    if graded:
        coll.adapted_mesh = lambda u, mesh: GRADED
    ds = 0.01 * math.sqrt((2 * math.pi * K3_LONG) ** 2 + 2.0)  # 0.01 turn in the arclength norm
    kw = {"max_steps": 40, "bounds": {"turns": (0.0, NC_LONG + 0.05)}, **settings}
    st = Settings("turns", ds=ds, ds_max=ds, chord=chord, **kw)
    writer = ResultWriter(out, {}) if out is not None else None
    cont = Continuer(coll, NewtonCorrector(1e-10, 8), st, prob.parameters, writer)
    return cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))


def test_branch_point_hidden_by_an_approximate_test_is_found_behind_the_point(tmp_path):
    """The tenth point's approximate test hides the branch point; the change is seen at the
    next step, both ends are re-tested exactly, and the zero is located behind the tenth
    point, where it is inserted (in the branch and in its CSV, which stay in arclength
    order). Without the re-test the branch point was reported 8e-4 turn off, without the
    look back it was missed; against the linear stability condition it is found to 1e-7 as
    with full Newton."""
    found = {}
    for chord in (False, True):
        br = _long_rod_straight(chord, tmp_path / f"chord{int(chord)}")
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
    assert hider.params["turns"] - NC_LONG == pytest.approx(1e-4, abs=5e-5)
    assert hider.step == bp.step and hider.exact  # located from the step before; re-tested
    assert 0 < bp.ds < hider.ds  # its arclength from the step's start
    for chord in (False, True):
        # measured 4.2e-8 both (the location at tol = 1e-10, as in test_rod_scenes): the
        # documented 1e-7
        assert abs(found[chord][1].params["turns"] - NC_LONG) <= 1e-7
    assert abs(bp.params["turns"] - found[False][1].params["turns"]) <= 1e-13  # measured 8e-15


@pytest.mark.parametrize(
    "case, settings",
    [
        ("a stop in the same step", {"bounds": {"turns": (0.0, NC_LONG + 5e-5)}}),
        ("the branch ending at the hider", {"max_steps": 10}),
        ("the subspace test, the hider adapted", {"bp_test": "subspace", "adapt_every": 10}),
    ],
)
def test_hidden_branch_point_found_where_no_next_step_would_re_test(case, settings):
    """Three ways the next step's look back would never come (found by review): a bound
    crossed in the step that reaches the hider (both ends are then re-tested before the stop
    is located), the branch's last step ending at the hider (re-tested when the branch ends),
    and the subspace test re-converging the hider on an adapted mesh (that step is corrected
    by Newton). The branch point is found as with full Newton."""
    graded = "adapted" in case
    turns = {}
    for chord in (False, True):
        br = _long_rod_straight(chord, graded=graded, **settings)
        bps = [p for p in br.special if p.type == "BP"]
        assert len(bps) == 1, (case, chord)
        turns[chord] = bps[0].params["turns"]
        assert [p.s for p in br.points] == sorted(p.s for p in br.points)
    assert abs(turns[True] - turns[False]) <= 1e-13  # measured <= 1.2e-14
    assert abs(turns[True] - NC_LONG) <= 1e-7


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
    found = {}
    for chord in (False, True):
        caplog.clear()
        with caplog.at_level(logging.DEBUG, logger="rodcont.continuation"):
            br = _long_rod_straight(chord, graded=True, adapt_every=10)
        bps = [p for p in br.special if p.type == "BP"]
        assert len(bps) == 1
        # Newton locates it at step 10, before the adaptation; the chord run behind step 10
        assert np.array_equal(bps[0].mesh, GRADED) == chord
        found[chord] = bps[0].params["turns"]
        hidden = [r for r in caplog.records if "hidden by step 10" in r.getMessage()]
        assert len(hidden) == int(chord)
    for chord in (False, True):
        assert abs(found[chord] - NC_LONG) <= 1e-7  # measured 4.20e-8 (Newton), 4.25e-8


@pytest.mark.parametrize("name", sorted(p.stem for p in CONFIGS.glob("*.yaml")))
def test_shipped_config_has_newtons_special_points(name, tmp_path):
    """Every shipped scene, chord against full Newton: the same labelled points, and the
    folds' and branch points' continuation parameter within 1e-9 (measured ≤ 9e-11, the
    elastica's secondary branch point; the rods' ≤ 5e-12: the noise of locating a
    near-singular point at tol = 1e-8). End points at a step count may differ by more: the
    arclength sequence drifts apart with the approximate tangents."""
    special = {}
    for chord in (False, True):
        cfg = config.load(CONFIGS / f"{name}.yaml")
        cfg["solver"]["chord"] = chord
        cfg["output"]["plot"] = False
        runner.run(cfg, tmp_path / str(chord))
        summary = json.loads((tmp_path / str(chord) / "summary.json").read_text())
        special[chord] = summary["special_points"]
        par = cfg["continuation"]["parameter"]
    a, b = special[False], special[True]
    assert [p["label"] for p in a] == [p["label"] for p in b]
    for p, q in zip(a, b, strict=True):
        if p["type"] in ("LP", "BP"):
            assert abs(p["parameters"][par] - q["parameters"][par]) <= 1e-9, p["label"]
