"""Command line: ``rodcont run``, ``rodcont plot``, ``rodcont scene``, ``rodcont extract``."""

from __future__ import annotations

import argparse
import logging
import sys
import traceback
from pathlib import Path

from . import __version__
from .config import ConfigError


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="rodcont", description=__doc__)
    ap.add_argument("--version", action="version", version=f"rodcont {__version__}")
    ap.add_argument("-v", "--verbose", action="store_true",
                    help="debug logging, tracebacks of errors (also after the subcommand)")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a continuation from a YAML config")
    r.add_argument("config", help="a YAML file, or the name of a shipped scene (rodcont scene)")
    r.add_argument("--out", help="output folder (default: output.dir or out/<config name>)")
    r.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a config value (typed as YAML); repeatable")
    p = sub.add_parser("plot", help="draw the bifurcation diagram of a run folder")
    p.add_argument("run_dir")
    p.add_argument("--x", help="x axis: parameter or monitor (default: continuation parameter)")
    p.add_argument("--y", help="y axis: parameter or monitor (default: first monitor)")
    p.add_argument("--out", help="PNG file")
    p.add_argument("--profile", metavar="LABEL",
                   help="draw the state profiles of solutions/LABEL.npz instead")
    sc = sub.add_parser("scene", help="list the shipped example configs, or print one "
                        "(`rodcont scene twisted_rod > my.yaml` gives a config to edit)")
    sc.add_argument("name", nargs="?", help="scene to print (omit to list them)")
    try:
        from .dna.cli import add_extract_parser

        add_extract_parser(sub)
    except ImportError:  # pragma: no cover - the DNA module is part of the package
        pass
    for sp in sub.choices.values():  # -v also after the subcommand (rodcont run -v ...)
        try:
            sp.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                            help="debug logging, tracebacks of errors")
        except argparse.ArgumentError:  # the subcommand has its own -v (extract)
            pass
    return ap


def _scene(name: str | None) -> int:
    from .config import shipped_scenes

    scenes = shipped_scenes()
    if name is None:
        for n, p in scenes.items():
            lines = p.read_text().splitlines()
            print(f"{n:26s} {lines[0].lstrip('# ')[:72] if lines else ''}")
        return 0
    key = name[:-5] if name.endswith(".yaml") else name
    if key not in scenes:
        raise ConfigError(f"scene: no shipped scene {name!r} (shipped: {', '.join(scenes)})")
    sys.stdout.write(scenes[key].read_text())
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("matplotlib").setLevel(logging.WARNING)
    try:
        if args.command == "run":
            from . import config, runner

            cfg = config.load(args.config, args.set)
            summary = runner.run(cfg, args.out)
            print(f"results in {summary['out']}: "
                  + ", ".join(f"{p['label']}" for p in summary["special_points"]))
            return 0
        if args.command == "plot":
            from .plotting import plot_all, plot_run

            if args.profile:
                from .profiles import plot_profile

                path = Path(args.run_dir) / "solutions" / f"{args.profile}.npz"
                if not path.exists():
                    found = sorted(p.stem for p in path.parent.glob("*.npz"))
                    raise ConfigError(f"--profile: no solution {args.profile!r} in "
                                      f"{path.parent} (labels: {found})")
                print(plot_profile(path, args.out))
                return 0
            if args.out:
                print(plot_run(args.run_dir, args.x, args.y, args.out))
            else:
                print("\n".join(str(p) for p in plot_all(args.run_dir, args.x, args.y)))
            return 0
        if args.command == "scene":
            return _scene(args.name)
        if args.command == "extract":
            from .dna.cli import run_extract

            return run_extract(args)
    except Exception as e:
        return _report(e, args.verbose)
    return 0


def _report(e: Exception, verbose: bool) -> int:
    """One line on stderr (with ``-v`` the traceback first); exit code 2 for what stops a run
    before it starts (config, problem code, missing files), 1 for a failure during it."""
    from .bvp import ProblemError
    from .problems import UserCodeError
    from .runner import RunError

    if verbose:
        traceback.print_exception(type(e), e, e.__traceback__, file=sys.stderr)
    hint = "" if verbose else " (-v for a traceback)"
    if isinstance(e, ConfigError | FileNotFoundError | KeyError):
        plain = isinstance(e, OSError) and e.filename is not None  # (errno, text, file)
        msg, code, hint = (str(e) if plain or not e.args else e.args[0]), 2, ""
    elif isinstance(e, UserCodeError | ProblemError):  # the problem's code or definition
        msg, code = str(e), 2
    elif isinstance(e, RunError):
        msg, code = f"{e} (results so far kept in {e.out})", 1
    else:  # e.g. a start that does not converge: nothing was computed
        msg, code = f"{type(e).__name__}: {e}", 1
    print(f"rodcont: error: {msg}{hint}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
