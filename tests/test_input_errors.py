"""Errors say where they happened (issue 15, items 5-8 and 12): user code named by piece, file
and line; -v after the subcommand; monitors probed at the start; a singular start names the
unknowns no equation uses; problem files relative to the config; no claim of kept results
before any step; rod sections of summary.json only for rod problems."""

import json
import textwrap

import pytest

from rodcont import runner
from rodcont.cli import main

USER = textwrap.dedent("""\
    import casadi as ca
    import numpy as np
    from rodcont.bvp import BVP
    from rodcont.problems import bratu


    def pinned(P=0.0, typo=False):
        p = BVP("pinned", parameters={"P": P})
        th = "thta" if typo else "theta"
        p.add_segment("s", ["theta", "m"],
                      lambda s, x, q: [x["m"], -q["P"] * ca.sin(x[th])],  # line 11
                      guess=lambda s, q: np.zeros((len(s), 2)))
        p.add_conditions("ends", lambda a, b, q: [a["theta"], b["theta"]])
        return p


    def broken_factory():
        return 3 + "x"  # line 18


    def not_a_problem():
        return 42


    def bad_monitor():
        p = bratu.build()
        p.add_monitor("theta0", lambda sol: sol.start("thta"))  # line 27
        return p


    def unused_free():
        p = bratu.build()
        p.add_parameter("Q", 0.0, free=True)
        p.add_conditions("extra", lambda a, b, q: [a["v"] + b["v"]])
        return p


    def bad_condition():
        p = bratu.build()
        p.conditions.clear()
        p.add_conditions("dirichlet", lambda a, b, q: [a["u"], b["uu"]])  # line 41
        return p


    def one_condition_short():
        p = bratu.build()
        p.conditions.clear()
        p.add_conditions("left", lambda a, b, q: [a["u"]])
        return p
""")


@pytest.fixture
def files(tmp_path, monkeypatch):
    """A problem file and a config in ``tmp_path/case``, run from ``tmp_path``."""
    case = tmp_path / "case"
    case.mkdir()
    (case / "myprob.py").write_text(USER)
    (case / "c.yaml").write_text(
        textwrap.dedent("""
        problem: myprob.py:pinned
        continuation: {parameter: P, ds: 1.0, max_steps: 3}
        output: {plot: false}
    """)
    )
    monkeypatch.chdir(tmp_path)
    return case


def _run(capsys, case, *args):
    rc = main(["run", str(case / "c.yaml"), "--out", str(case / "out"), *args])
    return rc, capsys.readouterr().err


def test_problem_file_is_found_beside_the_config(files, capsys):
    # the working directory is the config's parent: before, "file not found: myprob.py"
    rc, err = _run(capsys, files)
    assert rc == 0, err


def test_missing_problem_file_says_where_it_looked(files, capsys):
    rc, err = _run(capsys, files, "--set", "problem=nope.py:f")
    assert rc == 2
    assert str(files / "nope.py") in err and str(files.parent / "nope.py") in err


def test_typo_in_a_right_hand_side_names_segment_file_and_line(files, capsys):
    rc, err = _run(capsys, files, "--set", "problem_options={typo: true}")
    assert rc == 2  # before: "rodcont: error: thta"
    assert "segment 's': right-hand side" in err and "'thta'" in err
    assert f"{files / 'myprob.py'}:11" in err
    assert "Traceback" not in err and "kept" not in err


@pytest.mark.parametrize("where", ["after", "before"])
def test_verbose_after_or_before_the_subcommand_shows_the_traceback(files, capsys, where):
    args = ["run", str(files / "c.yaml"), "--set", "problem_options={typo: true}"]
    rc = main(args + ["-v"] if where == "after" else ["-v"] + args)  # before: -v rejected
    err = capsys.readouterr().err
    assert rc == 2
    assert "Traceback" in err and "x[th]" in err and "segment 's'" in err


def test_type_error_inside_a_factory_is_not_blamed_on_problem_options(files, capsys):
    rc, err = _run(capsys, files, "--set", "problem=myprob.py:broken_factory")
    assert rc == 2
    assert "problem_options" not in err
    assert "broken_factory" in err and f"{files / 'myprob.py'}:18" in err
    assert "TypeError" in err


def test_unknown_problem_option_is_a_config_error(files, capsys):
    rc, err = _run(capsys, files, "--set", "problem_options={stiffness: 2}")
    assert rc == 2 and "problem_options" in err and "stiffness" in err


def test_misspelled_factory_message(files, capsys):
    rc, err = _run(capsys, files, "--set", "problem=myprob.py:fctory")
    assert rc == 2
    assert "has no factory 'fctory'" in err and "pinned" in err  # closing quote, what exists


def test_factory_returning_something_else(files, capsys):
    rc, err = _run(capsys, files, "--set", "problem=myprob.py:not_a_problem")
    assert rc == 2  # before: AttributeError ... (partial results kept)
    assert "returned int" in err and "BVP" in err and "kept" not in err


def test_typo_in_a_condition_names_it(files, capsys):
    rc, err = _run(
        capsys,
        files,
        "--set",
        "problem=myprob.py:bad_condition",
        "--set",
        "continuation.parameter=lambda",
    )
    assert rc == 2
    assert "condition 'dirichlet'" in err and "uu" in err and "myprob.py:41" in err


def test_failing_monitor_refuses_the_run_at_the_start(files, capsys):
    rc, err = _run(
        capsys,
        files,
        "--set",
        "problem=myprob.py:bad_monitor",
        "--set",
        "continuation.parameter=lambda",
    )
    assert rc == 2  # before: exit 0, a warning per point and a NaN column
    assert "monitor 'theta0'" in err and "myprob.py:27" in err
    assert not (files / "out" / "branch_1.csv").exists()


def test_singular_start_names_the_unused_free_parameter(files, capsys):
    rc, err = _run(
        capsys,
        files,
        "--set",
        "problem=myprob.py:unused_free",
        "--set",
        "continuation.parameter=lambda",
        "--set",
        "solver.compile=false",
    )
    assert rc == 1
    assert "singular" in err and "free parameter 'Q'" in err
    assert "lambda" not in err.split("vanish")[0].split("columns of")[1]  # the fixed one
    assert "kept" not in err  # nothing was computed


def test_failure_during_the_run_says_where_results_are(files, capsys, monkeypatch):
    def fail(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(runner, "_switch", fail)  # after the first branch is written
    rc, err = _run(capsys, files)
    assert rc == 1
    assert "boom" in err and f"kept in {files / 'out'}" in err


def test_labels_only_monitor_as_a_switch_bound_refused(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        textwrap.dedent("""
        problem: twisted_rod
        continuation:
          parameter: turns
          switch: {at: BP1, bounds: {writhe_gauss: [-1.0, 1.0]}}
    """)
    )
    rc = main(["run", str(cfg), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2  # before: accepted, failed after the switch
    assert "continuation.switch.bounds.writhe_gauss" in err and "labelled points only" in err


@pytest.mark.parametrize("problem,rod", [("bratu", False), ("twisted_rod", True)])
def test_summary_has_rod_sections_only_for_rod_problems(tmp_path, problem, rod):
    cfg = tmp_path / "c.yaml"
    par = "turns" if rod else "lambda"
    cfg.write_text(
        f"problem: {problem}\ncontinuation: {{parameter: {par}, max_steps: 2}}\n"
        "discretization: {ntst: 4}\nsolver: {compile: false}\n"
        "output: {plot: false}\n"
    )
    assert main(["run", str(cfg), "--out", str(tmp_path / "o")]) == 0
    stored = json.loads((tmp_path / "o" / "summary.json").read_text())["config"]
    assert all((k in stored) == rod for k in ("rod", "load", "units"))
    assert "continuation" in stored


def test_plot_axis_typo_refused_before_the_run(files, capsys):
    rc, err = _run(capsys, files, "--set", "output={plot: true, plot_y: thta}")
    assert rc == 2 and "output.plot_y" in err and "'thta'" in err
    assert not (files / "out" / "branch_1.csv").exists()  # before: refused after the run


def test_problem_that_cannot_be_discretised_stops_before_the_start(files, capsys):
    rc, err = _run(
        capsys,
        files,
        "--set",
        "problem=myprob.py:one_condition_short",
        "--set",
        "continuation.parameter=lambda",
    )
    assert rc == 2  # before: exit 1 "(partial results kept ...)"
    assert "1 boundary/integral conditions but 2 are needed" in err and "kept" not in err


def test_plot_axis_may_be_any_branch_column(files, capsys):
    rc, err = _run(capsys, files, "--set", "output={plot: true, plot_y: error_estimate}")
    assert rc == 0, err
    assert (files / "out" / "bifurcation_error_estimate_vs_P.png").is_file()
