"""Acceptance of the structure-change engine (issue 11): the elastica below a wall in one run
from configs/elastica_wall.yaml, against the closed forms of elastica_wall_reference
(derived and checked against shooting there: docs/elastica_wall.md)."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from rodcont.config import load
from rodcont.problems import elastica_wall_reference as R
from rodcont.runner import build_problem, run

ROOT = Path(__file__).resolve().parents[1]
H = 0.1


@pytest.fixture(scope="module")
def wall_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("wall")
    cfg = load(ROOT / "configs" / "elastica_wall.yaml", ["output.plot=false"])
    run(cfg, out)
    summary = json.loads((out / "summary.json").read_text())
    rows = {b["id"]: list(csv.DictReader(open(out / b["file"]))) for b in summary["branches"]}
    return summary, rows


def _special(summary, kind):
    return [p for p in summary["special_points"] if p["type"] == kind]


def test_route_and_transitions(wall_run):
    summary, _ = wall_run
    assert [p["type"] for p in summary["special_points"]] == ["EP", "BP", "EP", "CE", "LC", "EP"]
    tr = summary["transitions"]
    assert [(t["at"], t["from_branch"], t["to_branch"]) for t in tr] == [
        ("CE1", 2, 3),
        ("LC1", 3, 4),
    ]
    assert [t["to_structure"]["contact"] for t in tr] == ["point", "line"]
    assert [b["structure"]["contact"] for b in summary["branches"]] == [
        "none",
        "none",
        "point",
        "line",
    ]
    assert all(t["start_newton_iterations"] <= 2 for t in tr)  # the point carries over
    assert summary["branches"][-1]["stop"]["kind"] == "bound"


def test_touch_and_line_contact_onset_against_closed_forms(wall_run):
    summary, _ = wall_run
    (ce,), (lc,) = _special(summary, "CE"), _special(summary, "LC")
    touch, start = R.touch(H), R.line_contact_start(H)
    # measured: CE P 3e-14, shortening 4e-16; LC P 5e-14, shortening 2e-16 (20 x 6)
    assert abs(ce["parameters"]["P"] - touch["P"]) < 1e-9
    assert abs(ce["monitors"]["end_shortening"] - touch["end_shortening"]) < 1e-10
    assert abs(lc["parameters"]["P"] - start["P"]) < 1e-9
    assert abs(lc["monitors"]["end_shortening"] - start["end_shortening"]) < 1e-10
    assert abs(lc["parameters"]["N"] - start["N"]) < 1e-8


def test_branches_against_closed_forms(wall_run):
    _, rows = wall_run
    point = rows[3]
    N = np.array([float(r["N"]) for r in point])
    assert N.min() >= -1e-9 and N[-1] > 60  # the contact pushes (N >= 0) and grows
    worst = 0.0
    for r in point[1:-1]:
        ref = R.point(float(r["P"]), H)
        worst = max(
            worst,
            abs(float(r["end_shortening"]) - ref["end_shortening"]),
            abs(float(r["N"]) - ref["N"]) / ref["N"],
        )
    assert worst < 1e-8  # measured 4e-12
    line = rows[4]
    worst = 0.0
    for r in line[1:-1]:
        ref = R.line(float(r["P"]), H)
        worst = max(
            worst,
            abs(float(r["end_shortening"]) - ref["end_shortening"]),
            abs(float(r["l"]) - ref["flat_length"]),
        )
        assert float(r["N1"]) > 0 and float(r["N2"]) > 0  # edge forces push
    assert worst < 1e-8  # measured 3e-12
    assert float(line[-1]["P"]) == pytest.approx(300.0, abs=1e-9)


def test_no_wall_no_contact_unknowns():
    cfg = load(ROOT / "configs" / "elastica.yaml", ["output.plot=false"])
    prob = build_problem(cfg)
    assert set(prob.parameters) == {"P", "Q"} and not prob.events and prob.rebuild is None
    cfg = load(ROOT / "configs" / "elastica_wall.yaml", ["output.plot=false"])
    assert build_problem(cfg).rebuild is not None
