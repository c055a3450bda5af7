"""Scene kinds: how a physics package (the rod's, a user's) plugs into the front ends.

The engine knows no physics. A package registers a :class:`SceneKind` — its problem
factories, the config sections they read, value checks of those sections and the pictures of
its runs — and the config reader, the runner and the plots take them from here. Kinds are
found through the ``rodcont.scenes`` entry-point group (``pyproject.toml``), so another
installed package can add its own; a source tree that is not installed falls back to the
packages shipped with rodcont.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

GROUP = "rodcont.scenes"
# modules registering kinds when no entry point is found (a source tree not installed)
SHIPPED = ("rodcont.rod.plugin", "rodcont.problems.plugin")


@dataclass
class SceneKind:
    """A family of scenes registered with the front ends.

    Attributes
    ----------
    name
        Recorded as ``scene_kind`` in summary.json (the plots find their pictures by it).
    factories
        Problem name → factory; each factory takes the kind's ``sections`` as keyword
        arguments (``rod={...}, load={...}``) besides ``problem_options``.
    sections
        Config sections the factories read, in the schema language of
        :data:`rodcont.config.SCHEMA` (``key: (types, default)``, nested dicts).
    check
        ``check(cfg)``: value checks of those sections (raises ``ConfigError``).
    plotter
        ``plotter(run_dir) -> [paths]``: the kind's pictures of a finished run.
    """

    name: str
    factories: dict[str, Callable[..., Any]]
    sections: dict[str, Any] = field(default_factory=dict)
    check: Callable[[dict], None] | None = None
    plotter: Callable[[Path], list[Path]] | None = None


_KINDS: dict[str, SceneKind] = {}
_loaded = False


def register(kind: SceneKind) -> None:
    """Add a kind (a second registration under the same name replaces the first)."""
    clash = {n for k in _KINDS.values() if k.name != kind.name for n in k.factories} & set(
        kind.factories
    )
    if clash:
        raise ValueError(f"scene kind {kind.name!r}: problem names {sorted(clash)} are taken")
    _KINDS[kind.name] = kind


def kinds() -> dict[str, SceneKind]:
    """Every registered kind (loading the registered packages on first use)."""
    global _loaded
    if not _loaded:
        _loaded = True
        modules = sorted({ep.value.split(":")[0] for ep in metadata.entry_points(group=GROUP)})
        for name in modules or SHIPPED:
            try:
                importlib.import_module(name)
            except ImportError as e:  # a broken plug-in must not break the others
                log.warning("scene package %s not loaded: %s", name, e)
    return _KINDS


def kind_of(problem: str) -> SceneKind | None:
    """The kind whose factories include ``problem`` (None: a built-in or user problem)."""
    return next((k for k in kinds().values() if problem in k.factories), None)


def sections() -> dict[str, Any]:
    """The config sections of every kind (section name → schema)."""
    out: dict[str, Any] = {}
    for k in kinds().values():
        out.update(k.sections)
    return out
