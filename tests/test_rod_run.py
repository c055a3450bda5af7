"""The default scene end to end: config → run → files → rod plots; physical units."""

from __future__ import annotations

import json

import pytest

from rodcont import config, runner
from rodcont.rod.plots import plot_rod_run
from rodcont.rod.stability import critical_turns


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("twisted_rod")
    cfg = config.load("configs/twisted_rod.yaml", ["output.plot=false"])
    return out, runner.run(cfg, out)


def test_default_config_runs_straight_bp_buckled_to_self_contact(default_run):
    out, summary = default_run
    labels = [p["label"] for p in summary["special_points"]]
    assert {"BP1", "LP1", "LP2", "UZ1"} <= set(labels)
    bp = next(p for p in summary["special_points"] if p["label"] == "BP1")
    assert abs(bp["parameters"]["turns"] - critical_turns(10.0, 1.0, 1.5, 1.0)) < 5e-13  # 3.4e-14
    assert summary["branches"][-1]["stop_reason"].startswith("UZ1 reached (event ")
    t = summary["timing"]  # reported, not asserted (timings are never asserted in tests)
    assert t["build_s"] >= 0 and t["continuation_s"] > 0


def test_rod_plots(default_run):
    out, _ = default_run
    files = plot_rod_run(out)
    names = {f.name for f in files}
    assert {
        "rod_extension_vs_turns.png",
        "rod_torque_vs_turns.png",
        "rod_BP1.png",
        "rod_UZ1.png",
    } <= names
    assert all(f.stat().st_size > 10_000 for f in files)


def test_physical_units_are_converted_and_reported_in_both_systems(tmp_path):
    # DNA-like: A = 50 nm, kT = 4.1 pN nm, L = 500 nm, f = 0.4 pN -> f L²/K0 = 0.4 * 500² / 205
    doc = {
        "problem": "twisted_rod",
        "rod": {"length": 500.0, "twist_stiffness": 1.5 * 50 * 4.1},
        "load": {"tension": 0.4},
        "units": {"system": "physical", "persistence_length_nm": 50.0, "kT_pN_nm": 4.1},
        "continuation": {
            "parameter": "turns",
            "ds": 0.5,
            "ds_max": 0.5,
            "max_steps": 10,
            "bounds": {"turns": [-1, 0.5]},
        },
        "discretization": {"ntst": 10},
        "output": {"plot": False},
    }
    summary = runner.run(config.validate(doc), tmp_path)
    ep = summary["special_points"][-1]
    F = 0.4 * 500.0**2 / (50 * 4.1)
    # unit conversions: measured <= 2.2e-16 relative (the default rel=1e-6 would hide a
    # wrong digit in kT or A)
    assert ep["parameters"]["tension"] == pytest.approx(F, rel=1e-14, abs=0)
    assert ep["monitors"]["tension_pN"] == pytest.approx(0.4, rel=1e-14, abs=0)
    assert ep["monitors"]["end_to_end_nm"] == pytest.approx(
        500.0 * ep["monitors"]["extension"], rel=1e-14, abs=0
    )
    assert ep["monitors"]["torque_pN_nm"] == pytest.approx(
        ep["monitors"]["torque"] * 50 * 4.1 / 500.0, rel=1e-14, abs=0
    )
    meta = json.loads((tmp_path / "summary.json").read_text())
    assert "end_to_end_nm" in meta["monitors"]


def test_impossible_physical_config_is_a_clean_error():
    doc = {
        "problem": "twisted_rod",
        "rod": {"length": 500.0},
        "load": {"tension": 0.4},
        "units": {"system": "physical", "persistence_length_nm": 50.0},
        "continuation": {"parameter": "turns"},
    }
    with pytest.raises(config.ConfigError, match="kT_pN_nm"):
        runner.run(config.validate(doc), None)
