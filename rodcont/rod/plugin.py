"""The rod's scene kind: its factories, config sections, checks and pictures
(:mod:`rodcont.registry`)."""

from __future__ import annotations

from ..registry import SceneKind, register
from . import scenes

NUM = (int, float)

SECTIONS = {
    "rod": {
        "length": (NUM + (type(None),), None),
        "bending_stiffness": (NUM + (type(None),), None),
        "twist_stiffness": (NUM + (type(None),), None),
        "bending_stiffness_2": (NUM + (type(None),), None),
        "formulation": ((str, type(None)), None),
    },
    # self-contact (passed as contact=...; absent: no contact unknowns)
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
}


def check(cfg: dict) -> None:
    """Values of the rod sections: stiffnesses and lengths > 0, a known unit system."""
    from ..config import ConfigError

    if cfg["units"]["system"] not in ("dimensionless", "physical"):
        raise ConfigError(
            f"units.system must be 'dimensionless' or 'physical', got {cfg['units']['system']!r}"
        )
    for sect in ("rod", "load", "contact"):
        for k, v in cfg[sect].items():
            if (
                isinstance(v, int | float)
                and k != "bending_stiffness_2"
                and v <= 0
                and not (sect == "load" and k == "tension" and v == 0)
            ):
                raise ConfigError(f"{sect}.{k} must be > 0, got {v}")


def _plots(run_dir):
    from .plots import plot_rod_run

    return plot_rod_run(run_dir)


register(SceneKind("rod", dict(scenes.REGISTRY), SECTIONS, check, _plots))
