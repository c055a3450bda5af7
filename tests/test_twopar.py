"""Two-parameter continuation of folds and branch points (issue 17), against closed forms."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from rodcont import twopar
from rodcont.bvp import BVP
from rodcont.collocation import Collocation
from rodcont.continuation import Continuer, Settings
from rodcont.correctors import NewtonCorrector
from rodcont.rod.stability import critical_turns
from rodcont.runner import initial_guess

ROOT = Path(__file__).resolve().parents[1]


def cusp_problem() -> BVP:
    """u' = 0 with u(0)³ − μ u(0) − λ = 0: folds on λ = −2u³, μ = 3u², a cusp at (0, 0)."""
    p = BVP("cusp", parameters={"lam": -2.0, "mu": 1.0})
    p.add_segment(
        "s", ["u"], lambda s, x, q: [0 * x["u"]], guess=lambda s, q: np.full((len(s), 1), -1.5)
    )
    p.add_conditions("cubic", lambda a, b, q: [a["u"] ** 3 - q["mu"] * a["u"] - q["lam"]])
    p.add_monitor("u0", lambda sol: sol.start("u"))
    return p


def test_fold_curve_through_a_cusp():
    prob = cusp_problem()
    coll = Collocation(prob, 4, 2, ["lam"])
    cont = Continuer(
        coll,
        NewtonCorrector(),
        Settings("lam", ds=0.1, ds_max=0.2, max_steps=60, bounds={"lam": (-3, 3)}),
        prob.parameters,
    )
    br = cont.follow(cont.start(initial_guess(coll, prob, cont.mesh)))
    lp = [p for p in br.special if p.type == "LP"][0]
    ext = twopar.start_guess(cont, lp, twopar.singular_point_bvp(prob, "lam", []))
    c2 = Collocation(ext, 4, 2, ["mu", "lam"])
    cont2 = Continuer(
        c2,
        NewtonCorrector(),
        Settings("mu", ds=-0.05, ds_max=0.1, max_steps=80, bounds={"mu": (-0.5, 2)}),
        ext.parameters,
    )
    curve = cont2.follow(cont2.start(initial_guess(c2, ext, cont2.mesh), direction=-1))
    # every point on the closed-form fold curve (measured 5.3e-10: the Newton tolerance)
    err = max(
        abs(p.params["lam"] + 2 * p.monitors["u0"] ** 3)
        + abs(p.params["mu"] - 3 * p.monitors["u0"] ** 2)
        for p in curve.points
    )
    assert err < 5e-9
    (cp,) = [p for p in curve.special if p.type == "CP"]
    assert abs(cp.params["mu"]) < 1e-12 and abs(cp.params["lam"]) < 1e-12  # measured 1e-29
    # through the cusp onto the other fold: λ = −2 (μ/3)^{3/2} at μ = 2
    end = curve.points[-1]
    assert end.params["mu"] == pytest.approx(2.0, abs=1e-12)
    assert end.params["lam"] == pytest.approx(-2 * (2 / 3) ** 1.5, abs=5e-9)


def test_buckling_curve_of_the_twisted_rod(tmp_path):
    from rodcont.cli import main

    cfg = tmp_path / "buck.yaml"
    cfg.write_text((ROOT / "configs" / "twisted_rod.yaml").read_text())
    out = tmp_path / "out"
    assert (
        main(
            [
                "run",
                str(cfg),
                "--out",
                str(out),
                "--set",
                "output.plot=false",
                "--set",
                "continuation.switch.at=[]",
                "--set",
                "continuation.two_parameter=[{at: BP1, parameter: tension, ds: 1.0,"
                " ds_max: 40.0, max_steps: 100, bounds: {tension: [1.0, 300.0]}}]",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    br = summary["branches"][-1]
    assert br["continues"] == "BP1" and br["parameters"] == ["tension", "turns"]
    rows = list(csv.DictReader(open(out / br["file"])))
    f = np.array([float(r["tension"]) for r in rows])
    n = np.array([float(r["turns"]) for r in rows])
    ref = np.array([critical_turns(fi, 1.0, 1.5, 1.0) for fi in f])
    # the linear-stability condition at every point (measured 2.7e-10 up to f = 300 at
    # 20 x 4; 4.1e-8 at f = 1000, as the one-parameter runs there)
    assert np.abs(n - ref).max() < 3e-9
    assert f.max() == pytest.approx(300.0, abs=1e-9)
