"""Built-in problems, by name, and loading of user problems from an explicitly named file."""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from pathlib import Path

from ..bvp import BVP


def _builtin() -> dict[str, Callable[..., BVP]]:
    from . import bratu, elastica

    table: dict[str, Callable[..., BVP]] = {"bratu": bratu.build, "elastica": elastica.build}
    try:  # rod scenes register themselves when the rod package is present
        from ..rod import scenes

        table.update(scenes.REGISTRY)
    except ImportError:
        pass
    return table


def builtin_names() -> list[str]:
    return sorted(_builtin())


def resolve(spec: str) -> Callable[..., BVP]:
    """A factory from a built-in name or ``path/to/file.py:factory``.

    The file is imported as a module: user code enters only through a file the config names.
    """
    table = _builtin()
    if spec in table:
        return table[spec]
    if ":" in spec and spec.split(":", 1)[0].endswith(".py"):
        path, name = spec.rsplit(":", 1)
        file = Path(path)
        if not file.is_file():
            raise FileNotFoundError(f"problem: file not found: {file}")
        mod_spec = importlib.util.spec_from_file_location(f"rodcont_user_{file.stem}", file)
        module = importlib.util.module_from_spec(mod_spec)
        mod_spec.loader.exec_module(module)
        if not hasattr(module, name):
            raise AttributeError(f"problem: {file} has no factory {name!r}")
        return getattr(module, name)
    raise KeyError(f"problem: unknown problem {spec!r}; built-in: {builtin_names()} "
                   f"or path/to/file.py:factory")
