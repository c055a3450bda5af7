"""Long rods (f L²/K0 = 1000) and hard cases: localized helix, boundary layers, many turns,
coarse NCOL = 2 warning."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Event, Settings
from rodcont.correctors import make_corrector
from rodcont.rod import scenes
from rodcont.rod.localized import localized_response
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess

K3 = 1.5


def run(F, ntst, ncol, n_stop, adapt_every=3, ds_max=4.0, max_steps=200, start=None):
    nc = critical_turns(F, 1.0, K3, 1.0)
    prob = scenes.twisted_rod(
        rod={"twist_stiffness": K3},
        load={"tension": F},
        turns=nc - 0.05 if start is None else start,
    )
    coll = Collocation(prob, ntst, ncol, ["turns"] + prob.free)
    st = Settings(
        "turns",
        ds=0.2,
        ds_max=0.2,
        max_steps=60,
        bounds={"turns": (0, nc + 0.03)},
        adapt_every=adapt_every,
    )
    cont = Continuer(coll, make_corrector("newton", 1e-10, 8), st, prob.parameters)
    straight = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    bp = [p for p in straight.special if p.type == "BP"][0]
    cont.set.bounds = {"turns": (n_stop, 50.0)}
    cont.set.ds_max, cont.set.max_steps = ds_max, max_steps
    cont.set.events = [Event("mirror_distance", 0.0, stop=True)]
    return cont, bp, cont.switch(bp)[0]


@pytest.fixture(scope="module")
def long_rod():
    return run(1000.0, 40, 4, n_stop=3.5)


def test_long_rod_approaches_the_localized_helix(long_rod):
    """Along the buckled branch, at the computed torque m = M / sqrt(K0 f), the turns and the
    extension approach the localized helix n(m), z(m) of the infinite rod. Its corrections come
    from the tails' decay over the half length: O(exp(-b sqrt(F))), b = sqrt(1 - m²/4).
    Where 100 exp(-b sqrt F) exceeds 1e-9 (m > 1.2) the measured ratio to it is 6 … 65
    (turns) and 1.1 … 7.1 (extension); below, the discretisation (error estimates <= 1e-7,
    superconvergent end values): measured <= 6.3e-10 (turns), 4.5e-11 (extension). Tolerances
    100 exp(-b sqrt F) + 1e-9 (turns: 2.9-17x the measured difference) and
    50 exp(-b sqrt F) + 3e-10 (extension: 7-190x; the ratio to the bound varies along m)."""
    F = 1000.0
    _, _, br = long_rod
    checked = 0
    for p in br.points[1:]:
        m = p.monitors["torque"] / np.sqrt(F)
        if not 0.2 < m < 1.9:
            continue
        n_loc, z_loc = localized_response(m, F, K3)
        tail = np.exp(-np.sqrt(1 - m * m / 4) * np.sqrt(F))
        assert abs(p.params["turns"] - n_loc) < 100 * tail + 1e-9, (m, p.params["turns"] - n_loc)
        assert abs(p.monitors["extension"] - z_loc) < 50 * tail + 3e-10, (
            m,
            p.monitors["extension"] - z_loc,
        )
        checked += 1
    assert checked > 20


def test_steep_boundary_layers_adapted_mesh_matches_a_fine_mesh(long_rod):
    """f = 1000: boundary layers of width sqrt(K0/f) = 0.03 L at the clamps and a localized
    loop. The adaptive 40-interval mesh agrees with a fixed 80-interval mesh, and beats a
    fixed 40-interval mesh."""
    cont, _, br = long_rod
    target = 5.0
    pa = min(br.points, key=lambda p: abs(p.params["turns"] - target))
    fine_cont, _, fine = run(1000.0, 80, 4, n_stop=4.9, adapt_every=0)
    coarse_cont, _, coarse = run(1000.0, 40, 4, n_stop=4.9, adapt_every=0)

    def z_at(b, n):  # extension at turns n by interpolation on the monotone part
        pts = [p for p in b.points[1:] if p.params["turns"] < 6.5]
        ns = np.array([p.params["turns"] for p in pts])
        zs = np.array([p.monitors["extension"] for p in pts])
        o = np.argsort(ns)
        return float(np.interp(n, ns[o], zs[o]))

    n0 = pa.params["turns"]
    za, zf = pa.monitors["extension"], z_at(fine, n0)
    ea = max(p.error for p in br.points[5:])
    ec = max(p.error for p in coarse.points[5:])
    # measured dz = -1.1e-10 (adapted 40), -1.4e-10 (fixed 40) against the fixed 80: the
    # extension is a superconvergent end value; the error estimates tell the meshes apart
    # (1.1e-5 against 3.7e-4)
    assert abs(za - zf) < 1e-9
    assert ea < ec  # adaptation reduces the error estimate of the same number of intervals


def test_many_turns_after_buckling_stay_on_the_branch(long_rod):
    """The buckled branch of the long rod runs from n = 6.74 down past 3.5 turns without a
    jump: the turns, the torque and the writhe change smoothly from point to point."""
    _, _, br = long_rod
    n = np.array([p.params["turns"] for p in br.points])
    M = np.array([p.monitors["torque"] for p in br.points])
    assert n[0] - n.min() > 3.0
    assert np.max(np.abs(np.diff(M))) < 3.0  # no jump between branches (steps ~ 1.5 in M)
    link = [abs(p.monitors["link_defect"]) for p in br.points if p.monitors["fuller_valid"]]
    assert max(link) < 2e-8  # the topology is kept: n = Tw + Wr all along (measured 2.1e-9)


def test_coarse_ncol2_warns(caplog):
    """NCOL = 2 on 6 intervals: the error estimate exceeds its tolerance and the engine says so
    (AUTO-07p drifts silently in this situation on the elastica)."""
    F = 10.0
    nc = critical_turns(F, 1.0, K3, 1.0)
    prob = scenes.twisted_rod(rod={"twist_stiffness": K3}, load={"tension": F}, turns=nc - 0.05)
    coll = Collocation(prob, 6, 2, ["turns"] + prob.free)
    st = Settings(
        "turns",
        ds=0.1,
        ds_max=0.5,
        max_steps=40,
        bounds={"turns": (0, nc + 0.03)},
        error_tolerance=1e-4,
    )
    cont = Continuer(coll, make_corrector("newton", 1e-10, 8), st, prob.parameters)
    with caplog.at_level(logging.WARNING, logger="rodcont.continuation"):
        straight = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
        bp = [p for p in straight.special if p.type == "BP"]
        cont.set.bounds = {"turns": (0.5, 3.0)}
        cont.set.max_steps = 40
        cont.switch(bp[0])
    assert any("error estimate" in r.getMessage() for r in caplog.records)
