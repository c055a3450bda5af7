"""YAML numbers without a dot (`1e-8`, `3e1`) are floats everywhere a config is read: files,
`--set`, parameters, bounds, events (issue 15, item 4); a one-name list key (item 12)."""

import textwrap

import pytest

from rodcont import config, runner

BRATU = textwrap.dedent("""
    problem: bratu
    parameters: {lambda: 1e-3}
    continuation:
      parameter: lambda
      ds: 1e-1
      ds_min: 1e-7
      bounds: {lambda: [-1e0, 3e1]}
      events: [{monitor: u_max, value: 5e-1}]
    solver: {tolerance: 1e-8}
    discretization: {error_tolerance: 1E-3}
""")


@pytest.mark.parametrize(
    "text,value",
    [
        ("1e-8", 1e-8),
        ("3e1", 30.0),
        ("-2E+3", -2000.0),
        ("+1.e2", 100.0),
        (".5e3", 500.0),
        ("1.0e-8", 1e-8),
        ("1.5", 1.5),
        ("10", 10),
        (".inf", float("inf")),
    ],
)
def test_floats_read_as_yaml_1_2(text, value):
    got = config.read_yaml(f"x: {text}")["x"]
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("text", ["1e", "e3", "x1e3", "1e3x", "BP1", "1.2.3"])
def test_non_numbers_stay_strings(text):
    assert config.read_yaml(f"x: {text}")["x"] == text


def test_config_file_with_exponent_floats(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(BRATU)
    cfg = config.load(p)  # before the fix: "solver.tolerance: expected int or float, got '1e-8'"
    assert cfg["solver"]["tolerance"] == 1e-8
    assert cfg["parameters"]["lambda"] == 1e-3
    assert cfg["continuation"]["bounds"]["lambda"] == [-1.0, 30.0]
    assert cfg["continuation"]["events"][0]["value"] == 0.5
    st = runner.settings_from(cfg, runner.build_problem(cfg))
    assert st.bounds["lambda"] == (-1.0, 30.0) and st.events[0].value == 0.5


@pytest.mark.parametrize(
    "override,key,value",
    [
        ("solver.tolerance=1e-13", ("solver", "tolerance"), 1e-13),
        ("parameters.lambda=1e-3", ("parameters", "lambda"), 1e-3),
        (
            "continuation.bounds.lambda=[-1e0, 5e0]",
            ("continuation", "bounds", "lambda"),
            [-1.0, 5.0],
        ),
        (
            "continuation.events=[{monitor: u_max, value: 2e0}]",
            ("continuation", "events"),
            [{"monitor": "u_max", "value": 2.0}],
        ),
        ("continuation.ds=-1e-1", ("continuation", "ds"), -0.1),
    ],
)
def test_set_overrides_with_exponent_floats(tmp_path, override, key, value):
    p = tmp_path / "c.yaml"
    p.write_text(BRATU)
    node = config.load(p, [override])
    for k in key:
        node = node[k]
    assert node == value


def test_switch_at_and_free_take_one_name():
    doc = {
        "problem": "elastica",
        "continuation": {"parameter": "P", "free": "Q", "switch": {"at": "BP1"}},
    }
    cfg = config.validate(doc)  # before: "continuation.switch.at: expected list, got 'BP1'"
    assert cfg["continuation"]["switch"]["at"] == ["BP1"]
    assert cfg["continuation"]["free"] == ["Q"]
    with pytest.raises(config.ConfigError, match=r"continuation.switch.at\[0\]"):
        config.validate({**doc, "continuation": {"parameter": "P", "switch": {"at": [1]}}})


def test_integral_exponent_float_for_an_integer_key():
    doc = {
        "problem": "bratu",
        "continuation": {"parameter": "lambda", "max_steps": 1e3},
        "discretization": {"ntst": 2e1},
    }
    cfg = config.validate(doc)  # before: "continuation.max_steps: expected int, got 1000.0"
    assert cfg["continuation"]["max_steps"] == 1000 and type(cfg["discretization"]["ntst"]) is int
    with pytest.raises(config.ConfigError, match="continuation.max_steps"):
        config.validate({**doc, "continuation": {"parameter": "lambda", "max_steps": 2.5}})
