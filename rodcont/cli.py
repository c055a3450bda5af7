"""Command line: ``rodcont run``, ``rodcont plot``, ``rodcont extract``."""

from __future__ import annotations

import argparse
import logging
import sys

from . import __version__
from .config import ConfigError


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="rodcont", description=__doc__)
    ap.add_argument("--version", action="version", version=f"rodcont {__version__}")
    ap.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a continuation from a YAML config")
    r.add_argument("config")
    r.add_argument("--out", help="output folder (default: output.dir or out/<config name>)")
    r.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a config value (typed as YAML); repeatable")
    p = sub.add_parser("plot", help="draw the bifurcation diagram of a run folder")
    p.add_argument("run_dir")
    p.add_argument("--x", help="x axis: parameter or monitor (default: continuation parameter)")
    p.add_argument("--y", help="y axis: parameter or monitor (default: first monitor)")
    p.add_argument("--out", help="PNG file")
    try:
        from .dna.cli import add_extract_parser

        add_extract_parser(sub)
    except ImportError:  # pragma: no cover - the DNA module is part of the package
        pass
    return ap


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

            if args.out:
                print(plot_run(args.run_dir, args.x, args.y, args.out))
            else:
                print("\n".join(str(p) for p in plot_all(args.run_dir, args.x, args.y)))
            return 0
        if args.command == "extract":
            from .dna.cli import run_extract

            return run_extract(args)
    except (ConfigError, FileNotFoundError, KeyError) as e:
        msg = e.args[0] if e.args else str(e)
        print(f"rodcont: error: {msg}", file=sys.stderr)
        return 2
    except Exception as e:  # solver failures etc.: message, no traceback (use -v for one)
        if args.verbose:
            raise
        print(f"rodcont: error: {type(e).__name__}: {e} (partial results kept; -v for a "
              "traceback)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
