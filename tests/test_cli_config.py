"""YAML + CLI: runs, overrides, results files, restarts, and clear errors."""

import csv
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from rodcont.cli import main
from rodcont.problems import bratu

BRATU = textwrap.dedent("""
    problem: bratu
    parameters: {lambda: 0.0}
    continuation:
      parameter: lambda
      ds: 0.1
      ds_max: 0.5
      max_steps: 60
      events: [{monitor: u_max, value: 1.0}]
    discretization: {ntst: 10, ncol: 4}
    output: {plot_y: u_max}
""")


def _write(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_run_writes_results(tmp_path):
    cfg = _write(tmp_path, BRATU)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["timing"]) >= {"build_s", "continuation_s", "steps", "newton_iterations"}
    sps = {p["label"]: p for p in summary["special_points"]}
    assert {"EP1", "LP1", "UZ1"} <= set(sps)
    lp = sps["LP1"]
    assert set(lp) >= {"label", "type", "branch", "step", "parameters", "monitors"}
    assert abs(lp["parameters"]["lambda"] - bratu.fold_lambda()) < 1e-9
    assert abs(sps["UZ1"]["monitors"]["u_max"] - 1.0) < 1e-9
    with open(out / summary["branches"][0]["file"]) as fh:
        rows = list(csv.DictReader(fh))
    assert {
        "step",
        "lambda",
        "u_max",
        "ds",
        "newton_iterations",
        "error_estimate",
        "test_fold",
        "test_bp_sign",
    } <= set(rows[0])
    # full double precision in the CSV
    lam = [float(r["lambda"]) for r in rows if r["label"] == "LP1"][0]
    assert lam == lp["parameters"]["lambda"]
    assert (out / "solutions" / "LP1.npz").is_file()
    with np.load(out / "branch_1.npz", allow_pickle=False) as z:  # plain arrays, no pickle
        assert z["u"].shape[0] == len(rows) and z["mesh"].shape[0] == len(rows)
    assert list(out.glob("bifurcation_*.png"))


def test_set_override_and_ipopt(tmp_path):
    cfg = _write(tmp_path, BRATU)
    out = tmp_path / "o2"
    assert (
        main(
            [
                "run",
                str(cfg),
                "--out",
                str(out),
                "--set",
                "solver.corrector=ipopt",
                "--set",
                "continuation.max_steps=40",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["solver"]["corrector"] == "ipopt"
    lp = [p for p in summary["special_points"] if p["type"] == "LP"][0]
    assert abs(lp["parameters"]["lambda"] - bratu.fold_lambda()) < 1e-9


def test_restart_from_label(tmp_path):
    cfg = _write(tmp_path, BRATU)
    out = tmp_path / "o3"
    assert main(["run", str(cfg), "--out", str(out)]) == 0
    out2 = tmp_path / "o4"
    assert (
        main(
            [
                "run",
                str(cfg),
                "--out",
                str(out2),
                "--set",
                f"continuation.restart={out}/solutions/UZ1.npz",
                "--set",
                "continuation.max_steps=5",
                "--set",
                "continuation.events=[]",
            ]
        )
        == 0
    )
    rows = list(csv.DictReader(open(out2 / "branch_1.csv")))
    first = json.loads((out / "summary.json").read_text())
    uz = [p for p in first["special_points"] if p["label"] == "UZ1"][0]
    assert abs(float(rows[0]["lambda"]) - uz["parameters"]["lambda"]) < 1e-12
    assert len(rows) >= 6


def test_user_problem_file(tmp_path):
    user = tmp_path / "myprob.py"
    user.write_text(
        textwrap.dedent("""
        import casadi as ca
        import numpy as np
        from rodcont.bvp import BVP

        def make(mu=1.0):
            # u'' + lam e^u = 0 written with a custom (mixed) boundary condition:
            # u(0) = 0, u(1) = 0 given as u(0) + u(1) = 0 and u(0) - u(1) = 0
            p = BVP("user", parameters={"lam": 0.0})
            p.add_segment("s", ["u", "v"], lambda s, x, q: [x["v"], -q["lam"] * ca.exp(x["u"])],
                          guess=lambda s, q: np.zeros((len(s), 2)))
            p.add_conditions("mixed", lambda a, b, q: [a["u"] + b["u"], mu * (a["u"] - b["u"])])
            p.add_monitor("v0", lambda sol: sol.start("v"))
            return p
    """)
    )
    cfg = _write(
        tmp_path,
        textwrap.dedent(f"""
        problem: {user}:make
        continuation: {{parameter: lam, ds: 0.1, ds_max: 0.5, max_steps: 50}}
        output: {{plot: false}}
    """),
    )
    out = tmp_path / "o5"
    assert main(["run", str(cfg), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    lp = [p for p in summary["special_points"] if p["type"] == "LP"][0]
    assert abs(lp["parameters"]["lam"] - bratu.fold_lambda()) < 1e-9


@pytest.mark.parametrize(
    "override,needle",
    [
        ("continuation.bogus=1", "continuation.bogus"),
        ("discretization.ntst=0", "discretization.ntst"),
        ("discretization.ncol=9", "discretization.ncol"),
        ("discretization.ntst=ten", "discretization.ntst"),
        ("continuation.ds_min=1.0", "ds_min"),
        ("solver.corrector=magic", "solver.corrector"),
        ("solver.chord=sometimes", "solver.chord"),
        ("continuation.parameter=mu", "continuation.parameter"),
        ("problem=nosuch", "nosuch"),
        ("problem=missing.py:f", "missing.py"),
        ("parameters.zeta=1", "parameters.zeta"),
        ("continuation.events=[{monitor: nosuch, value: 1}]", "nosuch"),
    ],
)
def test_bad_config_gives_one_clear_message(tmp_path, capsys, override, needle):
    cfg = _write(tmp_path, BRATU)
    rc = main(["run", str(cfg), "--out", str(tmp_path / "x"), "--set", override])
    err = capsys.readouterr().err
    assert rc != 0
    assert needle in err and "Traceback" not in err


def test_missing_config_file_subprocess(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "rodcont.cli", "run", str(tmp_path / "no.yaml")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "config file not found" in r.stderr and "Traceback" not in r.stderr


def test_step_failure_keeps_results(tmp_path):
    # ds_min half of ds: one Newton iteration cannot follow the fold with such steps
    cfg = _write(tmp_path, BRATU)
    out = tmp_path / "o6"
    rc = main(
        [
            "run",
            str(cfg),
            "--out",
            str(out),
            "--set",
            "solver.max_iterations=1",
            "--set",
            "continuation.ds_min=0.05",
            "--set",
            "continuation.ds=0.1",
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "ds_min" in summary["branches"][0]["stop_reason"]
    assert summary["branches"][0]["points"] >= 1
    assert (out / "branch_1.csv").stat().st_size > 0
    assert np.isfinite(summary["timing"]["continuation_s"])


def test_every_shipped_config_is_valid():
    from pathlib import Path

    from rodcont import config, runner

    for path in sorted(Path(__file__).parent.parent.glob("configs/*.yaml")):
        cfg = config.load(path)
        prob = runner.build_problem(cfg)
        runner.settings_from(cfg, prob)  # parameter, bounds and events resolve


def test_extract_through_the_main_cli(tmp_path, capsys):
    from rodcont.dna.synthetic import CurveSpec, generate_curves, write_response_csv

    specs = [
        CurveSpec(force_pN=f, theta_rad=th, K3_over_K0=k)
        for f, th, k in [(0.5, 0.44, 1.8), (1.0, 0.47, 1.7)]
    ]
    data = generate_curves(specs, A_nm=50.0, kT=4.1, length_nm=16000.0)
    csv_path = tmp_path / "d.csv"
    write_response_csv(data, csv_path)
    rc = main(
        [
            "extract",
            str(csv_path),
            "--contour-length-nm",
            "16000",
            "--persistence-length",
            "50",
            "--kT",
            "4.1",
            "--out",
            str(tmp_path / "x"),
            "--no-plot",
        ]
    )
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "x" / "extraction.csv")))
    assert [round(float(r["theta_rad"]), 6) for r in rows] == [0.44, 0.47]
    assert [round(float(r["K3_over_K0"]), 6) for r in rows] == [1.8, 1.7]


@pytest.mark.parametrize(
    "name,message",
    [("writhe_gauss", "labelled points only"), ("no_such_monitor", "neither a parameter")],
)
def test_event_on_a_label_only_or_unknown_monitor_refused(tmp_path, capsys, name, message):
    # a labels-only monitor is never evaluated at ordinary points: refused before any step
    text = textwrap.dedent(f"""
        problem: twisted_rod
        continuation:
          parameter: turns
          events: [{{monitor: {name}, value: 0.0}}]
    """)
    out = tmp_path / "o"
    rc = main(["run", str(_write(tmp_path, text)), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc != 0 and message in err and "continuation.events[0].monitor" in err
    assert not (out / "branch_1.csv").exists()
