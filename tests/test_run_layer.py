"""The run layer: branches of several problems in one run, rebuilt at events (issue 11.1).

Bratu's problem is split into two glued segments where u_max reaches 1 (a structure change
that changes nothing physically): the run must carry the point over, continue in the same
direction and find the fold of the closed form on the rebuilt problem, with one set of
labels, branch ids and files.
"""

import json

import casadi as ca
import numpy as np
import pytest

from rodcont.bvp import BVP
from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import NewtonCorrector
from rodcont.problems import bratu
from rodcont.results import ResultWriter
from rodcont.run import Rebuilt, Run
from rodcont.runner import initial_guess


def _rhs(s, x, q):
    return [x["v"], -q["lambda"] * ca.exp(x["u"])]


def one_segment() -> BVP:
    p = BVP("bratu1", parameters={"lambda": 0.0}, structure={"segments": 1})
    p.add_segment("all", ["u", "v"], _rhs, guess=lambda s, q: np.zeros((len(s), 2)))
    p.add_conditions("ends", lambda a, b, q: [a["u"], b["u"]])
    p.add_monitor("u_max", lambda sol: float(np.max(sol.nodes("u"))))
    p.add_event("u_max", 1.0, kind="SP", action="rebuild")
    p.rebuild = lambda sol, stop: Rebuilt(
        two_segments(),
        pieces={"left": ("all", 0.0, 0.5), "right": ("all", 0.5, 1.0)},
        structure={"segments": 2},
    )
    return p


def two_segments() -> BVP:
    p = BVP("bratu2", parameters={"lambda": 0.0})
    for name in ("left", "right"):
        p.add_segment(name, ["u", "v"], _rhs, length=0.5)
    p.add_conditions("ends", lambda a, b, q: [a["left", "u"], b["right", "u"]])
    p.glue("left", "right")
    p.add_monitor("u_max", lambda sol: float(np.max(sol.nodes("u"))))
    return p


def make(prob, settings, writer, stats):
    coll = Collocation(prob, 10, 4, [settings.parameter])
    return Continuer(coll, NewtonCorrector(), settings, prob.parameters, writer, stats=stats)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_rebuild_at_event_continues_to_the_closed_form_fold(tmp_path, direction):
    writer = ResultWriter(tmp_path, {})
    run = Run(make, writer)
    prob = one_segment()
    st = Settings(
        "lambda", ds=0.1 * direction, ds_max=0.5, max_steps=60, bounds={"lambda": (-0.5, 5.0)}
    )
    cont = run.continuer(prob, st)
    start = cont.start(initial_guess(cont.coll, prob, cont.mesh), direction=direction)
    branches = run.follow(cont, start)
    if direction < 0:  # downwards u_max never reaches 1: one branch to the bound
        assert len(branches) == 1 and branches[0].stop.kind == "bound"
        return
    first, second = branches
    assert first.stop.kind == "event" and first.stop.event.action == "rebuild"
    sp = first.special[-1]
    assert sp.type == "SP" and abs(sp.monitors["u_max"] - 1.0) < 1e-9
    # the rebuilt branch starts at the event's parameter and goes on upwards to the fold
    assert second.parent == sp.label and second.points[0].params["lambda"] == sp.params["lambda"]
    assert second.points[1].params["lambda"] > sp.params["lambda"]
    lps = [p for p in second.special if p.type == "LP"]
    # 2 x 10 intervals of 4 points: the 20 x 4 error (measured +2.2e-15, bench_core 2.9e-13)
    assert len(lps) == 1 and abs(lps[0].params["lambda"] - bratu.fold_lambda()) < 3e-12
    # the structure change does not disturb the point: re-converged in <= 2 iterations
    summary = json.loads((tmp_path / "summary.json").read_text())
    (tr,) = summary["transitions"]
    assert tr["at"] == sp.label and tr["from_branch"] == 1 and tr["to_branch"] == 2
    assert tr["from_structure"] == {"segments": 1} and tr["to_structure"] == {"segments": 2}
    assert tr["start_newton_iterations"] <= 2
    assert [b["structure"] for b in summary["branches"]] == [{"segments": 1}, {"segments": 2}]
    assert [b["id"] for b in summary["branches"]] == [1, 2]
    labels = [p["label"] for p in summary["special_points"]]
    assert len(labels) == len(set(labels))  # one labelling over both problems
    assert (tmp_path / "branch_2.csv").exists() and (tmp_path / "solutions" / "LP1.npz").exists()
    # statistics are the run's: both problems' steps (60 = max_steps of the second branch)
    assert run.stats.steps >= 60 + len(first.points) - 2


def test_rebuild_without_hook_ends_the_branch():
    prob = one_segment()
    prob.rebuild = None
    run = Run(make)
    cont = run.continuer(prob, Settings("lambda", ds=0.1, ds_max=0.5, max_steps=60))
    (br,) = run.follow(cont, cont.start(initial_guess(cont.coll, prob, cont.mesh)))
    assert br.stop.kind == "event" and br.special[-1].type == "SP"


def test_rebuild_from_an_unknown_old_segment_is_named():
    from rodcont.bvp import ProblemError

    prob = one_segment()
    prob.rebuild = lambda sol, stop: Rebuilt(two_segments(), pieces={"left": ("nope", 0, 0.5)})
    run = Run(make)
    cont = run.continuer(prob, Settings("lambda", ds=0.1, ds_max=0.5, max_steps=60))
    with pytest.raises(ProblemError, match="new segment 'left' is taken from 'nope'"):
        run.follow(cont, cont.start(initial_guess(cont.coll, prob, cont.mesh)))
