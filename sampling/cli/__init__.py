"""The ``roa`` command: one module per sub-command, registered in :data:`COMMANDS`.

    roa tlroa --case seed|CASE.toml [--system pre-fault|post-fault] [--n-initial N] [--horizon T] --out DIR
    roa train --case seed|CASE.toml [--system pre-fault|post-fault] [--budget N] [--batch-size B] --out DIR
    roa fit STORE [--run NAME] --out DIR
    roa query MODEL POINTS.csv|POINTS.npy [--out FILE.csv|FILE.npy]
    roa slice MODEL --normal 1,1,1,1 --intercept 30 [--resolution N] --out FIG.png
    roa cct --case seed|CASE.toml --model MODEL [--verify] [--t-max S] [--executor SPEC] [--out DIR]
    roa study STUDY.toml --out DIR [--executor SPEC]
    roa network CASE.toml [--scan SCAN.csv] [--equivalents each|one|K] --out DIR
    roa basins PROBLEM.py [--points N] [--seed S] [--from POINTS] [--study] [--executor SPEC] --out DIR

``roa --version`` prints the installed package version (``pyproject.toml``'s).  Bad paths, files and options end with a one-line ``roa: error: ...`` and exit status 2, never a
traceback.  A new command is a module here with ``add_parser(subparsers)`` (which registers the
sub-parser and sets ``func``, the function that runs it and returns the exit status) plus its
name in :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .common import CLIError, OneLineParser

__all__ = ["main", "build_parser", "CLIError", "COMMANDS"]

#: The sub-commands, each a module of this package, in the order ``roa --help`` lists them.
COMMANDS = ("tlroa", "train", "fit", "query", "slice", "cct", "study", "network", "basins")


def build_parser() -> argparse.ArgumentParser:
    """The ``roa`` argument parser with every command of :data:`COMMANDS`."""
    from surrogate.model_file import package_version

    p = OneLineParser(prog="roa", description="Region of attraction of converter plants: TLRoA, surrogate, slices.")
    p.add_argument("--version", action="store_true", help=f"print the version ({package_version()}) and exit")
    sub = p.add_subparsers(dest="command", parser_class=OneLineParser)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return p


def main(argv=None) -> int:
    """Run ``roa`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.version:
            from surrogate.model_file import package_version

            print(f"roa (wpp-roa) {package_version()}")
            return 0
        if not getattr(args, "command", None):
            raise CLIError(f"a command is required ({', '.join(COMMANDS)}); see roa --help")
        return args.func(args)
    except CLIError as exc:
        print(f"roa: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"roa: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("roa: interrupted", file=sys.stderr)
        return 130
