"""Branch switching with its own settings, structured stops, one store of test values."""

import dataclasses

import pytest

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings, SwitchSettings
from rodcont.correctors import NewtonCorrector
from rodcont.problems import elastica
from rodcont.runner import initial_guess


@pytest.fixture(scope="module")
def trivial():
    prob = elastica.build()
    coll = Collocation(prob, 20, 4, ["P", "Q"])
    st = Settings("P", ds=5, ds_max=5, max_steps=30, bounds={"P": (-1, 50)}, adapt_every=0)
    cont = Continuer(coll, NewtonCorrector(), st, prob.parameters)
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    return cont, br, [p for p in br.special if p.type == "BP"][0]


def test_stop_names_the_bound(trivial):
    _, br, _ = trivial
    assert br.stop.kind == "bound" and br.stop.name == "P" and br.stop.value == 50.0
    assert br.stop.label == br.special[-1].label
    assert br.stop_reason == f"{br.special[-1].label} reached (bound P = 50)"


def test_switch_settings_apply_to_the_switched_branch_only(trivial):
    cont, _, bp = trivial
    before = dataclasses.replace(cont.set)
    sw = SwitchSettings(ds=10.0, ds_max=1.5, max_steps=6, bounds={"P": (0, 200)})
    br = cont.switch(bp, settings=sw)[0]
    assert cont.set == before  # the run's settings are not touched
    assert len(br.points) == 7 and br.stop.kind == "max_steps"
    steps = [abs(p.ds) for p in br.points[1:]]
    assert max(steps) <= 1.5  # the first step too (it took ds = 10 before)


def test_switch_sides(trivial):
    cont, _, bp = trivial
    sw = SwitchSettings(ds_max=2.0, max_steps=4, bounds={"P": (0, 200)})
    pos = cont.switch(bp, settings=sw)[0]
    neg = cont.switch(bp, settings=dataclasses.replace(sw, side="negative"))[0]
    both = cont.switch(bp, settings=dataclasses.replace(sw, side="both"))
    ypos = pos.points[-1].monitors["midpoint_deflection"]
    yneg = neg.points[-1].monitors["midpoint_deflection"]
    assert ypos * yneg < 0 and abs(ypos + yneg) < 1e-10  # mirror images
    assert [b.points[-1].monitors["midpoint_deflection"] for b in both] == pytest.approx(
        [ypos, yneg], abs=1e-10
    )
    with pytest.raises(ValueError, match="side"):
        SwitchSettings(side="up")


def test_settings_parameter_must_be_the_first_free_one():
    prob = elastica.build()
    coll = Collocation(prob, 10, 4, ["P", "Q"])
    with pytest.raises(ValueError, match="first free parameter"):
        Continuer(coll, NewtonCorrector(), Settings("Q"), prob.parameters)


def test_point_keeps_its_test_values_once(trivial):
    _, br, _ = trivial
    p = br.points[1]
    assert "bp_sign" not in p.__dict__ and p.bp_sign == p.tests["bp_sign"]
    assert p.logdet == p.tests["bp_logdet"]
