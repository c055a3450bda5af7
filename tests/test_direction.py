"""Runs started downwards (negative ``ds`` or ``direction``): no false branch point at the start.

The branch-point tests depend on the orientation of the bordered matrix's last row (the
tangent); a start that reverses the tangent must test with the reversed one (issue 15.1).
"""

import math

import numpy as np
import pytest

from rodcont.problems import bratu, elastica


@pytest.mark.parametrize("bp_test", ["determinant", "subspace"])
@pytest.mark.parametrize("chord", [True, False])
def test_bratu_downwards_has_no_branch_point(continuer, bp_test, chord):
    cont, start = continuer(
        bratu.build(),
        10,
        4,
        ["lambda"],
        ds=-0.1,
        ds_max=0.5,
        max_steps=50,
        bounds={"lambda": (-1.0, 5.0)},
        bp_test=bp_test,
        chord=chord,
    )
    assert start.tangent[cont.ipar] < 0
    br = cont.follow(start)
    assert [p.type for p in br.special] == ["EP", "EP"]
    assert br.special[-1].params["lambda"] == pytest.approx(-1.0, abs=1e-10)


@pytest.mark.parametrize("bp_test", ["determinant", "subspace"])
def test_elastica_downwards_finds_only_the_true_branch_point(continuer, bp_test):
    prob = elastica.build()
    prob.parameters["P"] = 60.0  # between the first two branch points, 4π² and 80.76
    cont, start = continuer(
        prob,
        20,
        6,
        ["P", "Q"],
        ds=-5.0,
        ds_max=5.0,
        max_steps=40,
        bounds={"P": (-1.0, 100.0)},
        adapt_every=0,
        bp_test=bp_test,
    )
    br = cont.follow(start)
    bps = [p.params["P"] for p in br.special if p.type == "BP"]
    assert len(bps) == 1, bps
    # measured −4e-11 (the upward run's error at this mesh)
    assert abs(bps[0] - 4 * math.pi**2) < 1e-9


def test_direction_argument_reverses_like_a_negative_step(continuer):
    from rodcont.collocation import Collocation
    from rodcont.continuation import Continuer, Settings
    from rodcont.correctors import NewtonCorrector
    from rodcont.runner import initial_guess

    prob = bratu.build()
    coll = Collocation(prob, 10, 4, ["lambda"])
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings("lambda", ds=0.1, max_steps=30, bounds={"lambda": (-0.5, 5.0)}),
        prob.parameters,
    )
    start = cont.start(initial_guess(coll, prob, cont.mesh), direction=-1.0)
    br = cont.follow(start)
    assert np.all(np.diff([p.params["lambda"] for p in br.points]) < 0)
    assert [p.type for p in br.special] == ["EP", "EP"]
