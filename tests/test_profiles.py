"""Callable state profiles of labelled solutions, from memory and from solutions/LABEL.npz."""

import math

import numpy as np
import pytest

from rodcont.config import load
from rodcont.problems import bratu
from rodcont.profiles import load_profile, plot_profile
from rodcont.runner import run


@pytest.fixture(scope="module")
def bratu_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bratu")
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    cfg = load(root / "configs" / "bratu.yaml", ["output.plot=false"])
    run(cfg, out)
    return out


def test_profile_from_file_matches_closed_form_at_the_fold(bratu_run):
    prof = load_profile(bratu_run / "solutions" / "LP1.npz")
    assert prof.states() == ["u", "v"] and prof.segment_names == ["bratu"]
    th = bratu.fold_theta()  # the fold's exact solution
    s = np.linspace(0, 1, 57)  # off the mesh and stage nodes
    u = prof(s)[0]
    # 10 x 4 adapted mesh: measured max error 2.2e-7 (interval interiors: O(h^5), not the
    # O(h^8) of the mesh points)
    assert np.abs(u - bratu.exact_solution(th, s)).max() < 2e-6
    assert prof.state("v", 0.0) == pytest.approx(4.0, abs=1e-7)  # u'(0) = θ tanh(θ/4) = 4
    assert prof.params["lambda"] == pytest.approx(bratu.fold_lambda(), abs=1e-9)
    with pytest.raises(KeyError, match="no state"):
        prof.state("w", 0.5)


def test_profile_in_memory_equals_the_file(bratu_run, continuer):
    cont, start = continuer(bratu.build(), 10, 4, ["lambda"], ds=0.1, ds_max=0.5, max_steps=60)
    br = cont.follow(start)
    lp = [p for p in br.special if p.type == "LP"][0]
    mem = cont.solution(lp).profile()
    s = np.linspace(0, 1, 11)
    disk = load_profile(bratu_run / "solutions" / "LP1.npz")
    np.testing.assert_allclose(mem(s), disk(s), rtol=0, atol=1e-9)  # two runs: same fold
    # at the mesh nodes the profile returns the unknowns themselves
    sig, X = cont.solution(lp).sample_segment(0)
    np.testing.assert_array_equal(mem.at_sigma(sig), X.T)


def test_multi_segment_profile_and_plot(tmp_path, continuer):
    cont, start = continuer(bratu.build(segments=2), 5, 3, ["lambda"], ds=0.1, max_steps=5)
    br = cont.follow(start)
    prof = cont.solution(br.points[-1]).profile()
    assert len(prof.segment_names) == 2
    with pytest.raises(KeyError, match="name one"):
        prof(0.1)
    a, b = prof.segment_names
    # continuity at the junction, each segment in its own arc length
    np.testing.assert_allclose(
        prof(prof.segments[0].length, a)[:, 0], prof(0.0, b)[:, 0], atol=1e-12
    )
    from rodcont.results import ResultWriter

    w = ResultWriter(tmp_path, {})
    pt = br.points[-1]
    pt.label = "UZ9"
    w.add_special(br, pt, prof.arrays())
    png = plot_profile(tmp_path / "solutions" / "UZ9.npz")
    assert png.endswith("profile_UZ9.png") and math.isfinite(
        load_profile(tmp_path / "solutions" / "UZ9.npz")(0.05, a)[0, 0]
    )


def test_glue_two_segments_gives_the_one_segment_fold(continuer):
    import casadi as ca

    from rodcont.bvp import BVP, ProblemError

    p = BVP("bratu2", parameters={"lambda": 0.0})
    rhs = lambda s, x, q: [x["v"], -q["lambda"] * ca.exp(x["u"])]  # noqa: E731
    zero = lambda s, q: np.zeros((len(s), 2))  # noqa: E731
    p.add_segment("left", ["u", "v"], rhs, length=0.5, guess=zero)
    p.add_segment("right", ["u", "v"], rhs, length=0.5, guess=zero)
    p.add_conditions("ends", lambda a, b, q: [a["left", "u"], b["right", "u"]])
    p.glue("left", "right")
    with pytest.raises(ProblemError, match="not in both"):
        p.glue("left", "right", ["w"])
    cont, start = continuer(p, 10, 4, ["lambda"], ds=0.1, ds_max=0.5, max_steps=60)
    lp = [q for q in cont.follow(start).special if q.type == "LP"]
    # 2 x 10 intervals of 4 points: measured fold error 3e-13
    print("FOLDERR", lp[0].params["lambda"] - bratu.fold_lambda())
    assert len(lp) == 1 and abs(lp[0].params["lambda"] - bratu.fold_lambda()) < 3e-12


def test_cli_plots_a_profile_and_names_missing_labels(bratu_run, tmp_path):
    from rodcont.cli import main

    png = tmp_path / "p.png"
    assert main(["plot", str(bratu_run), "--profile", "LP1", "--out", str(png)]) == 0
    assert png.stat().st_size > 1000
    assert main(["plot", str(bratu_run), "--profile", "XX9"]) == 2


def test_switch_side_from_yaml(tmp_path):
    from rodcont.cli import main

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    ys = {}
    for side in ("positive", "negative"):
        out = tmp_path / side
        assert (
            main(
                [
                    "run",
                    str(root / "configs" / "elastica.yaml"),
                    "--out",
                    str(out),
                    "--set",
                    "output.plot=false",
                    "--set",
                    f"continuation.switch.side={side}",
                    "--set",
                    "continuation.switch.max_steps=5",
                ]
            )
            == 0
        )
        import json

        s = json.loads((out / "summary.json").read_text())
        last = [b for b in s["branches"] if b["parent"]][0]
        import csv

        rows = list(csv.DictReader(open(out / last["file"])))
        ys[side] = float(rows[-1]["midpoint_deflection"])
    assert ys["positive"] * ys["negative"] < 0
    assert (
        main(
            [
                "run",
                str(root / "configs" / "elastica.yaml"),
                "--out",
                str(tmp_path / "x"),
                "--set",
                "continuation.switch.side=up",
            ]
        )
        == 2
    )


def test_solution_names_unknown_states_and_segments(continuer):
    cont, start = continuer(bratu.build(segments=2), 5, 3, ["lambda"], ds=0.1, max_steps=1)
    sol = cont.solution(start)
    with pytest.raises(KeyError, match="no state 'thta'; states"):
        sol.start("thta")
    with pytest.raises(KeyError, match="name the segment"):
        sol.start("u")
    with pytest.raises(KeyError, match="no segment 'zz'"):
        sol.start("u", "zz")


def test_restart_path_beside_the_config(tmp_path):
    import shutil

    from rodcont.cli import main

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    first = tmp_path / "first"
    assert (
        main(
            [
                "run",
                str(root / "configs" / "bratu.yaml"),
                "--out",
                str(first),
                "--set",
                "output.plot=false",
            ]
        )
        == 0
    )
    cfg_dir = tmp_path / "scene"
    cfg_dir.mkdir()
    shutil.copytree(first / "solutions", cfg_dir / "sol")
    text = (root / "configs" / "bratu.yaml").read_text()
    (cfg_dir / "c.yaml").write_text(text)
    assert (
        main(
            [
                "run",
                str(cfg_dir / "c.yaml"),
                "--out",
                str(tmp_path / "again"),
                "--set",
                "output.plot=false",
                "--set",
                "continuation.restart=sol/LP1.npz",
                "--set",
                "continuation.max_steps=3",
            ]
        )
        == 0
    )
