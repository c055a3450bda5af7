"""Run configuration: YAML → validated nested dict with defaults.

Every key is declared in :data:`SCHEMA`; unknown keys, wrong types and impossible values raise
:class:`ConfigError` naming the key. Configs are data: nothing in them is evaluated.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from .collocation import NCOL_RANGE


class ConfigError(ValueError):
    """A configuration that cannot be run; the message names the offending key."""


NUM = (int, float)
REQUIRED = object()

# key: (types, default). A nested dict is a section; "*" allows free keys of that type.
SCHEMA: dict[str, Any] = {
    "problem": ((str,), REQUIRED),
    "problem_options": ((dict,), {}),
    # rod scenes (passed to the scene factory as rod=..., load=..., units=...)
    "rod": {
        "length": (NUM + (type(None),), None),
        "bending_stiffness": (NUM + (type(None),), None),
        "twist_stiffness": (NUM + (type(None),), None),
        "bending_stiffness_2": (NUM + (type(None),), None),
        "formulation": ((str, type(None)), None),
    },
    # self-contact of a rod scene (passed as contact=...; absent: no contact)
    "contact": {
        "radius": (NUM + (type(None),), None),
    },
    "load": {
        "tension": (NUM + (type(None),), None),
    },
    "units": {
        "system": ((str,), "dimensionless"),
        "kT_pN_nm": (NUM + (type(None),), None),
        "persistence_length_nm": (NUM + (type(None),), None),
    },
    "parameters": {"*": (NUM, None)},
    "continuation": {
        "parameter": ((str,), REQUIRED),
        "start": (NUM + (type(None),), None),
        "stop": (NUM + (type(None),), None),
        "direction": ((int,), 1),
        "bounds": {"*": ((list,), None)},
        "free": ((list,), []),
        "ds": (NUM, 0.01),
        "ds_min": (NUM, 1e-7),
        "ds_max": (NUM, 0.5),
        "max_steps": ((int,), 100),
        "theta": (NUM, 1.0),
        "events": ((list,), []),
        "detect_folds": ((bool,), True),
        "detect_branch_points": ((bool,), True),
        "locate_tolerance": (NUM, 1e-10),
        "bp_test": ((str,), "determinant"),
        "nullspace_dimension": ((int,), 2),
        "switch": {
            "at": ((list,), []),
            "both_directions": ((bool,), False),
            "max_steps": ((int, type(None)), None),
            "ds": (NUM + (type(None),), None),
            "ds_max": (NUM + (type(None),), None),
            "bounds": {"*": ((list,), None)},
        },
        "restart": ((str, type(None)), None),
    },
    "discretization": {
        "ntst": ((int,), 10),
        "ncol": ((int,), 4),
        "adapt": ((bool, int), True),
        "error_tolerance": (NUM, 1e-3),
    },
    "solver": {
        "corrector": ((str,), "newton"),
        "tolerance": (NUM, 1e-8),
        "max_iterations": ((int,), 8),
        "compile": ((bool,), True),
        "chord": ((bool,), True),
    },
    "output": {
        "dir": ((str, type(None)), None),
        "plot": ((bool,), True),
        "plot_x": ((str, type(None)), None),
        "plot_y": ((str, type(None)), None),
    },
}


def _tname(types) -> str:
    return " or ".join("null" if t is type(None) else t.__name__ for t in types)


def _check_type(key: str, value: Any, types) -> None:
    if isinstance(value, bool) and bool not in types:
        raise ConfigError(f"{key}: expected {_tname(types)}, got {value!r}")
    if not isinstance(value, types):
        raise ConfigError(f"{key}: expected {_tname(types)}, got {value!r}")


def _apply(schema: dict, data: Any, path: str) -> dict:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'}: expected a mapping, got {data!r}")
    out: dict[str, Any] = {}
    free = schema.get("*")
    for key, value in data.items():
        full = f"{path}.{key}" if path else str(key)
        if key in schema and key != "*":
            spec = schema[key]
            if isinstance(spec, dict):
                out[key] = _apply(spec, value, full)
            else:
                _check_type(full, value, spec[0])
                out[key] = value
        elif free is not None:
            _check_type(full, value, free[0])
            out[key] = value
        else:
            known = ", ".join(k for k in schema if k != "*")
            raise ConfigError(f"unknown key {full!r} (known here: {known})")
    for key, spec in schema.items():
        if key == "*" or key in out:
            continue
        full = f"{path}.{key}" if path else key
        if isinstance(spec, dict):
            out[key] = _apply(spec, {}, full)
        elif spec[1] is REQUIRED:
            raise ConfigError(f"missing required key {full!r}")
        else:
            out[key] = copy.deepcopy(spec[1])
    return out


def _check_values(cfg: dict) -> None:
    d, c, s = cfg["discretization"], cfg["continuation"], cfg["solver"]
    if d["ntst"] < 1:
        raise ConfigError(f"discretization.ntst must be >= 1, got {d['ntst']}")
    if not NCOL_RANGE[0] <= d["ncol"] <= NCOL_RANGE[1]:
        raise ConfigError(f"discretization.ncol must be in {list(NCOL_RANGE)}, got {d['ncol']}")
    if not isinstance(d["adapt"], bool) and d["adapt"] < 0:
        raise ConfigError(f"discretization.adapt must be true, false or >= 0, got {d['adapt']}")
    for k in ("ds_min", "ds_max", "locate_tolerance", "theta"):
        if c[k] <= 0:
            raise ConfigError(f"continuation.{k} must be > 0, got {c[k]}")
    if c["ds"] == 0:
        raise ConfigError("continuation.ds must be nonzero")
    if c["ds_min"] > c["ds_max"]:
        raise ConfigError(
            f"continuation.ds_min ({c['ds_min']}) must not exceed continuation.ds_max "
            f"({c['ds_max']})"
        )
    if c["max_steps"] < 1:
        raise ConfigError(f"continuation.max_steps must be >= 1, got {c['max_steps']}")
    if c["bp_test"] not in ("determinant", "subspace"):
        raise ConfigError(f"continuation.bp_test must be 'determinant' or 'subspace', got "
                          f"{c['bp_test']!r}")
    if not 1 <= c["nullspace_dimension"] <= 6:
        raise ConfigError(f"continuation.nullspace_dimension must be in 1..6, got "
                          f"{c['nullspace_dimension']}")
    if c["direction"] not in (-1, 1):
        raise ConfigError(f"continuation.direction must be 1 or -1, got {c['direction']}")
    for sect, bounds in (("continuation.bounds", c["bounds"]),
                         ("continuation.switch.bounds", c["switch"]["bounds"])):
        for k, v in bounds.items():
            if len(v) != 2 or not all(isinstance(x, NUM) for x in v) or v[0] >= v[1]:
                raise ConfigError(f"{sect}.{k} must be [low, high] with low < high, got {v}")
    for i, ev in enumerate(c["events"]):
        key = f"continuation.events[{i}]"
        if not isinstance(ev, dict) or set(ev) - {"monitor", "value", "stop"} or \
                "monitor" not in ev or "value" not in ev:
            raise ConfigError(f"{key} must be {{monitor: NAME, value: X[, stop: bool]}}, "
                              f"got {ev!r}")
        _check_type(f"{key}.value", ev["value"], NUM)
        _check_type(f"{key}.stop", ev.get("stop", False), (bool,))
    if cfg["units"]["system"] not in ("dimensionless", "physical"):
        raise ConfigError(f"units.system must be 'dimensionless' or 'physical', got "
                          f"{cfg['units']['system']!r}")
    for sect in ("rod", "load", "contact"):
        for k, v in cfg[sect].items():
            if isinstance(v, int | float) and k != "bending_stiffness_2" and v <= 0 \
                    and not (sect == "load" and k == "tension" and v == 0):
                raise ConfigError(f"{sect}.{k} must be > 0, got {v}")
    if s["corrector"] not in ("newton", "ipopt"):
        raise ConfigError(f"solver.corrector must be 'newton' or 'ipopt', got {s['corrector']!r}")
    if s["tolerance"] <= 0 or s["max_iterations"] < 1:
        raise ConfigError("solver.tolerance must be > 0 and solver.max_iterations >= 1")


def validate(data: Any) -> dict:
    """Defaults filled in and every key and value checked."""
    cfg = _apply(SCHEMA, data, "")
    _check_values(cfg)
    return cfg


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.c=VALUE`` with VALUE typed as YAML (``--set solver.corrector=ipopt``)."""
    if "=" not in text:
        raise ConfigError(f"--set expects key.path=value, got {text!r}")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as e:
        raise ConfigError(f"--set {key}: cannot parse value {raw!r}: {e}") from None
    return key.strip().split("."), value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for p in path[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {'.'.join(path)}: {p!r} is not a section")
        node[path[-1]] = value
    return data


def load(path: str | Path, overrides: list[str] | None = None) -> dict:
    """Read, override and validate a YAML config."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping")
    data = apply_overrides(data, overrides or [])
    cfg = validate(data)
    cfg["_source"] = str(p)
    return cfg
