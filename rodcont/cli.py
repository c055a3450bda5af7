"""Command line: ``rodcont run``, ``rodcont sweep``, ``rodcont plot``, ``rodcont scene``,
``rodcont extract``."""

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
    ap.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        help="debug logging, tracebacks of errors (also after the subcommand)",
    )
    ap.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="no progress and no log lines but warnings and errors",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a continuation from a YAML config")
    r.add_argument("config", help="a YAML file, or the name of a shipped scene (rodcont scene)")
    r.add_argument("--out", help="output folder (default: output.dir or out/<config name>)")
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a config value (typed as YAML); repeatable",
    )
    _quiet(r)
    w = sub.add_parser("sweep", help="one run per combination of grid values")
    w.add_argument("config")
    w.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY.PATH=V1,V2,...",
        help="values of a config key (typed as YAML, as --set); repeatable: "
        "every combination is run",
    )
    w.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a config value for every run; repeatable",
    )
    w.add_argument("--out", required=True, help="sweep folder (one run folder per combination)")
    where = w.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: the core count)"
    )
    where.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="run on this Dask distributed cluster (pip install rodcont[dask])",
    )
    _quiet(w)
    p = sub.add_parser("plot", help="draw the bifurcation diagram of a run folder")
    p.add_argument("run_dir")
    p.add_argument("--x", help="x axis: parameter or monitor (default: continuation parameter)")
    p.add_argument("--y", help="y axis: parameter or monitor (default: first monitor)")
    p.add_argument("--out", help="PNG file")
    p.add_argument(
        "--profile", metavar="LABEL", help="draw the state profiles of solutions/LABEL.npz instead"
    )
    sc = sub.add_parser(
        "scene",
        help="list the shipped example configs, or print one "
        "(`rodcont scene twisted_rod > my.yaml` gives a config to edit)",
    )
    sc.add_argument("name", nargs="?", help="scene to print (omit to list them)")
    try:
        from .dna.cli import add_extract_parser

        add_extract_parser(sub)
    except ImportError:  # pragma: no cover - the DNA module is part of the package
        pass
    for sp in sub.choices.values():  # -v also after the subcommand (rodcont run -v ...)
        try:
            sp.add_argument(
                "-v",
                "--verbose",
                action="store_true",
                default=argparse.SUPPRESS,
                help="debug logging, tracebacks of errors",
            )
        except argparse.ArgumentError:  # the subcommand has its own -v (extract)
            pass
    return ap


def _quiet(sub: argparse.ArgumentParser) -> None:
    """``-q`` after the subcommand too (SUPPRESS: absent, it leaves the top-level value)."""
    sub.add_argument(
        "-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="as rodcont -q"
    )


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
    live = _logging(args)
    try:
        if args.command == "run":
            from . import config, runner
            from .progress import RunProgress

            cfg = config.load(args.config, args.set)
            progress = None if args.quiet else RunProgress(live, cfg["output"]["plot_y"])
            summary = runner.run(cfg, args.out, progress)
            if not args.quiet:
                print(
                    f"results in {summary['out']}: "
                    + ", ".join(f"{p['label']}" for p in summary["special_points"])
                )
            return 0
        if args.command == "sweep":
            return _sweep(args, live)
        if args.command == "plot":
            from .plotting import plot_all, plot_run

            if args.profile:
                from .profiles import plot_profile

                path = Path(args.run_dir) / "solutions" / f"{args.profile}.npz"
                if not path.exists():
                    found = sorted(p.stem for p in path.parent.glob("*.npz"))
                    raise ConfigError(
                        f"--profile: no solution {args.profile!r} in "
                        f"{path.parent} (labels: {found})"
                    )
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
    except KeyboardInterrupt:
        print("rodcont: interrupted (results so far kept)", file=sys.stderr)
        return 130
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


def _logging(args):
    """Log lines to stderr; on a terminal (and without -q) through the progress line."""
    from .progress import LiveLine, LiveLogHandler

    live = LiveLine() if sys.stderr.isatty() and not args.quiet else None
    handler = LiveLogHandler(live) if live else logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, handlers=[handler])
    logging.getLogger("matplotlib").setLevel(logging.WARNING)
    return live


def _sweep(args, live) -> int:
    from .progress import SweepProgress
    from .sweep import plan, run_sweep

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    jobs = plan(args.config, args.grid, args.set, args.out)
    progress = None if args.quiet else SweepProgress(live)
    meta = {"config": str(args.config), "grid": args.grid, "set": args.set}
    jobs = run_sweep(jobs, args.out, args.workers, args.scheduler, progress, meta)
    failed = [j for j in jobs if j.result["status"] != "ok"]
    if not args.quiet:
        print(
            f"sweep of {len(jobs)} runs in {args.out}: {len(jobs) - len(failed)} ok"
            + (f", {len(failed)} not ok (see sweep.json)" if failed else "")
        )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
