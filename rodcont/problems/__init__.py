"""Built-in problems, by name, and loading of user problems from an explicitly named file.

User code (a problem file's factory, and the right-hand sides, conditions, integrals, guesses
and monitors of any problem) is run through :func:`guard`, so that an exception raised inside
it is reported as a :class:`UserCodeError` naming the piece and the file and line where it was
raised, not as a fault of the config.
"""

from __future__ import annotations

import functools
import importlib.util
import sysconfig
import traceback
from collections.abc import Callable
from pathlib import Path

from ..bvp import BVP

_PACKAGE = Path(__file__).resolve().parent.parent  # rodcont/
_LIBRARIES = tuple(
    Path(sysconfig.get_paths()[k]).resolve() for k in ("stdlib", "purelib", "platlib")
)


class UserCodeError(RuntimeError):
    """An exception raised inside a problem's own code.

    Parameters
    ----------
    what
        The piece that raised it (``"segment 's': right-hand side"``, ``"monitor 'u_max'"``,
        ``"problem factory 'f.py:make'"``).
    error
        The exception (kept as ``__cause__``: ``rodcont -v`` prints its traceback).
    """

    def __init__(self, what: str, error: BaseException):
        self.what, self.error = what, error
        self.where = _location(error)
        detail = f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
        if isinstance(error, KeyError) and len(error.args) == 1:  # str() adds quotes
            key = error.args[0]
            detail = (
                f"KeyError: {key}"
                if isinstance(key, str) and " " in key
                else f"KeyError: no key {key!r}"
            )
        at = f" at {self.where}" if self.where else ""
        super().__init__(f"{what} raised {detail}{at}")


def _is_library(path: Path) -> bool:
    return any(path.is_relative_to(d) for d in (_PACKAGE, *_LIBRARIES))


def _location(error: BaseException) -> str | None:
    """``file:line`` of the innermost frame of ``error`` in user code (outside rodcont, the
    standard library and installed packages), else of its innermost frame."""
    frames = traceback.extract_tb(error.__traceback__)
    if not frames:
        return None
    user = [f for f in frames if not _is_library(Path(f.filename).resolve())]
    f = (user or frames)[-1]
    code = (f.line or "").strip()
    return f"{f.filename}:{f.lineno}" + (
        f" ({code[:77]}...)" if len(code) > 80 else f" ({code})" if code else ""
    )


def _wrap(fn: Callable, what: str) -> Callable:
    if getattr(fn, "_rodcont_guarded", False):
        return fn

    @functools.wraps(fn)
    def call(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except UserCodeError:
            raise
        except Exception as e:
            raise UserCodeError(what, e) from e

    call._rodcont_guarded = True
    return call


def guard(prob: BVP) -> BVP:
    """Wrap every callable of ``prob`` (in place) so that its exceptions become
    :class:`UserCodeError` naming the segment, condition, integral or monitor."""
    for seg in prob.segments:
        seg.rhs = _wrap(seg.rhs, f"segment {seg.name!r}: right-hand side")
        if callable(seg.length):
            seg.length = _wrap(seg.length, f"segment {seg.name!r}: length")
        if seg.guess is not None:
            seg.guess = _wrap(seg.guess, f"segment {seg.name!r}: starting guess")
    for c in prob.conditions:
        c.fn = _wrap(c.fn, f"condition {c.name!r}")
    for itg in prob.integrals:
        itg.fn = _wrap(itg.fn, f"integral {itg.name!r}")
    for m in prob.monitors:
        m.fn = _wrap(m.fn, f"monitor {m.name!r}")
    return prob


def _builtin() -> dict[str, Callable[..., BVP]]:
    from .. import registry
    from . import bratu, elastica

    table: dict[str, Callable[..., BVP]] = {"bratu": bratu.build, "elastica": elastica.build}
    for kind in registry.kinds().values():  # scene packages register their factories
        table.update(kind.factories)
    return table


def builtin_names() -> list[str]:
    return sorted(_builtin())


def is_builtin(spec: str) -> bool:
    return spec in _builtin()


def problem_file(spec: str, base: str | Path | None = None) -> Path | None:
    """The file of a ``path/to/file.py:factory`` spec (None for a built-in name).

    A relative path is looked up in ``base`` (the config file's folder) first, then in the
    working directory; :class:`FileNotFoundError` names both places."""
    if spec in _builtin() or ":" not in spec or not spec.split(":", 1)[0].endswith(".py"):
        return None
    file = Path(spec.rsplit(":", 1)[0]).expanduser()
    places = (
        [file]
        if file.is_absolute()
        else ([Path(base) / file] if base is not None else []) + [Path.cwd() / file]
    )
    for p in places:
        if p.is_file():
            return p.resolve()
    raise FileNotFoundError(
        f"problem: file not found: {file} (looked for "
        + " and ".join(str(p) for p in dict.fromkeys(places))
        + ")"
    )


def resolve(spec: str, base: str | Path | None = None) -> Callable[..., BVP]:
    """A factory from a built-in name or ``path/to/file.py:factory``.

    The file is imported as a module: user code enters only through a file the config names.
    A relative path is resolved against ``base`` (the config file's folder), then the working
    directory (see :func:`problem_file`).
    """
    table = _builtin()
    if spec in table:
        return table[spec]
    file = problem_file(spec, base)
    if file is not None:
        name = spec.rsplit(":", 1)[1]
        mod_spec = importlib.util.spec_from_file_location(f"rodcont_user_{file.stem}", file)
        module = importlib.util.module_from_spec(mod_spec)
        try:
            mod_spec.loader.exec_module(module)
        except Exception as e:
            raise UserCodeError(f"problem file {str(file)!r} (importing it)", e) from e
        if not callable(getattr(module, name, None)):
            found = [
                k
                for k, v in vars(module).items()
                if callable(v)
                and not k.startswith("_")
                and getattr(v, "__module__", None) == module.__name__
            ]
            raise AttributeError(
                f"problem: {file} has no factory {name!r} (functions defined there: {found})"
            )
        return getattr(module, name)
    raise KeyError(
        f"problem: unknown problem {spec!r}; built-in: {builtin_names()} or path/to/file.py:factory"
    )
