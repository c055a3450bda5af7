"""Run configuration: YAML → validated nested dict with defaults.

Every key is declared in :data:`SCHEMA`; unknown keys, wrong types and impossible values raise
:class:`ConfigError` naming the key. Configs are data: nothing in them is evaluated.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import yaml

from . import registry
from .collocation import NCOL_RANGE


class ConfigError(ValueError):
    """A configuration that cannot be run; the message names the offending key."""


class Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e-8``, ``3e1``, ``-2E+3`` are numbers.

    PyYAML follows YAML 1.1, whose floats need a dot (``1.0e-8``), so ``1e-8`` would be the
    string ``'1e-8'``. Every YAML read of rodcont goes through :func:`read_yaml`.
    """


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"),
)


def read_yaml(text: str) -> Any:
    """Parse YAML text as data (safe loader, YAML 1.2 floats; see :class:`Loader`)."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - Loader is a SafeLoader


NUM = (int, float)
REQUIRED = object()

# key: (types, default). A nested dict is a section; "*" allows free keys of that type.
SCHEMA: dict[str, Any] = {
    "problem": ((str,), REQUIRED),
    "problem_options": ((dict,), {}),
    "parameters": {"*": (NUM, None)},
    "continuation": {
        "parameter": ((str,), REQUIRED),
        "start": (NUM + (type(None),), None),
        "stop": (NUM + (type(None),), None),
        "direction": ((int,), 1),
        "bounds": {"*": ((list,), None)},
        "free": ((list, str), []),  # a single name is a one-element list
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
            "at": ((list, str), []),  # as free
            "both_directions": ((bool,), False),
            "side": ((str,), "positive"),
            "max_steps": ((int, type(None)), None),
            "ds": (NUM + (type(None),), None),
            "ds_max": (NUM + (type(None),), None),
            "bounds": {"*": ((list,), None)},
        },
        "restart": ((str, type(None)), None),
        "two_parameter": ((list,), []),  # [{at: LP1, parameter: tension, ds, ...}]
    },
    "discretization": {
        "ntst": ((int, dict), 10),  # every segment, or segment -> NTST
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


def _integral(value: Any, types) -> Any:
    """``max_steps: 1e3`` (a float in YAML 1.2) for a key that takes an integer: 1000."""
    if isinstance(value, float) and int in types and float not in types and value.is_integer():
        return int(value)
    return value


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
                value = _integral(value, spec[0])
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


def _name_list(section: dict, key: str, full: str) -> None:
    """``key: NAME`` is read as ``key: [NAME]``; every entry must be a name."""
    if isinstance(section[key], str):
        section[key] = [section[key]]
    for i, v in enumerate(section[key]):
        if not isinstance(v, str):
            raise ConfigError(f"{full}[{i}]: expected a name, got {v!r}")


TWO_PARAMETER_KEYS = {"at", "parameter", "ds", "ds_max", "max_steps", "bounds", "direction"}


def _check_two_parameter(c: dict) -> None:
    for i, e in enumerate(c["two_parameter"]):
        key = f"continuation.two_parameter[{i}]"
        if not isinstance(e, dict) or "at" not in e or "parameter" not in e:
            raise ConfigError(
                f"{key} must be {{at: LABEL, parameter: NAME[, ds, ds_max, "
                f"max_steps, bounds, direction]}}, got {e!r}"
            )
        unknown = set(e) - TWO_PARAMETER_KEYS
        if unknown:
            raise ConfigError(
                f"{key}: unknown key(s) {sorted(unknown)}; known: {sorted(TWO_PARAMETER_KEYS)}"
            )
        for k in ("ds", "ds_max"):
            if k in e:
                _check_type(f"{key}.{k}", e[k], NUM)
        if "max_steps" in e:
            _check_type(f"{key}.max_steps", e["max_steps"], (int,))
        for name, v in (e.get("bounds") or {}).items():
            if not (isinstance(v, list) and len(v) == 2):
                raise ConfigError(f"{key}.bounds.{name} must be [low, high], got {v!r}")


def _check_values(cfg: dict) -> None:
    d, c, s = cfg["discretization"], cfg["continuation"], cfg["solver"]
    _check_two_parameter(c)
    _name_list(c, "free", "continuation.free")
    _name_list(c["switch"], "at", "continuation.switch.at")
    for seg, n in d["ntst"].items() if isinstance(d["ntst"], dict) else [(None, d["ntst"])]:
        key = "discretization.ntst" + ("" if seg is None else f".{seg}")
        if isinstance(n, float) and n.is_integer():
            n = int(n)
            if seg is None:
                d["ntst"] = n
            else:
                d["ntst"][seg] = n
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"{key} must be an integer >= 1, got {n!r}")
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
    if c["switch"]["side"] not in ("positive", "negative", "both"):
        raise ConfigError(
            f"continuation.switch.side must be 'positive', 'negative' or "
            f"'both', got {c['switch']['side']!r}"
        )
    if c["bp_test"] not in ("determinant", "subspace"):
        raise ConfigError(
            f"continuation.bp_test must be 'determinant' or 'subspace', got {c['bp_test']!r}"
        )
    if not 1 <= c["nullspace_dimension"] <= 6:
        raise ConfigError(
            f"continuation.nullspace_dimension must be in 1..6, got {c['nullspace_dimension']}"
        )
    if c["direction"] not in (-1, 1):
        raise ConfigError(f"continuation.direction must be 1 or -1, got {c['direction']}")
    for sect, bounds in (
        ("continuation.bounds", c["bounds"]),
        ("continuation.switch.bounds", c["switch"]["bounds"]),
    ):
        for k, v in bounds.items():
            if len(v) != 2 or not all(isinstance(x, NUM) for x in v) or v[0] >= v[1]:
                raise ConfigError(f"{sect}.{k} must be [low, high] with low < high, got {v}")
    for i, ev in enumerate(c["events"]):
        key = f"continuation.events[{i}]"
        if (
            not isinstance(ev, dict)
            or set(ev) - {"monitor", "value", "stop"}
            or "monitor" not in ev
            or "value" not in ev
        ):
            raise ConfigError(
                f"{key} must be {{monitor: NAME, value: X[, stop: bool]}}, got {ev!r}"
            )
        _check_type(f"{key}.value", ev["value"], NUM)
        _check_type(f"{key}.stop", ev.get("stop", False), (bool,))
    for kind in registry.kinds().values():  # the scene kinds' own sections
        if kind.check is not None:
            kind.check(cfg)
    if s["corrector"] not in ("newton", "ipopt"):
        raise ConfigError(f"solver.corrector must be 'newton' or 'ipopt', got {s['corrector']!r}")
    if s["tolerance"] <= 0 or s["max_iterations"] < 1:
        raise ConfigError("solver.tolerance must be > 0 and solver.max_iterations >= 1")


def validate(data: Any) -> dict:
    """Defaults filled in and every key and value checked."""
    cfg = _apply({**SCHEMA, **registry.sections()}, data, "")
    _check_values(cfg)
    return cfg


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.c=VALUE`` with VALUE typed as YAML (``--set solver.corrector=ipopt``)."""
    if "=" not in text:
        raise ConfigError(f"--set expects key.path=value, got {text!r}")
    key, raw = text.split("=", 1)
    try:
        value = read_yaml(raw)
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


def scenes_dir() -> Path | None:
    """The folder of the shipped example configs: ``rodcont/configs`` in an installed package
    (the checkout's ``configs/`` mapped as package data, see pyproject.toml), else the
    checkout's ``configs/``; None if neither exists."""
    here = Path(__file__).resolve().parent
    if (here / "configs").is_dir():
        return here / "configs"
    root = here.parent  # a checkout: its pyproject.toml beside configs/
    if (root / "pyproject.toml").is_file() and (root / "configs").is_dir():
        return root / "configs"
    return None


def shipped_scenes() -> dict[str, Path]:
    """Shipped example configs by name (``twisted_rod`` → ``.../configs/twisted_rod.yaml``)."""
    d = scenes_dir()
    return {p.stem: p for p in sorted(d.glob("*.yaml"))} if d else {}


def find_config(path: str | Path) -> Path:
    """A config file: ``path`` if it is a file, else the shipped scene of that name
    (``twisted_rod`` or ``twisted_rod.yaml``)."""
    p = Path(path)
    if p.is_file():
        return p
    scenes = shipped_scenes()
    if p.parent == Path(".") and p.stem in scenes and p.suffix in ("", ".yaml"):
        return scenes[p.stem]
    raise ConfigError(
        f"config file not found: {p} (nor the name of a shipped scene: "
        f"{', '.join(scenes) or 'none found'}; `rodcont scene` lists them)"
    )


def load(path: str | Path, overrides: list[str] | None = None) -> dict:
    """Read, override and validate a YAML config (a file, or a shipped scene by name)."""
    p = find_config(path)
    try:
        data = read_yaml(p.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping")
    data = apply_overrides(data, overrides or [])
    cfg = validate(data)
    cfg["_source"] = str(p)
    return cfg
