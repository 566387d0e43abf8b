"""What every ``roa`` command shares: the one-line error, its parser, checks of options and paths."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

__all__ = ["CLIError", "OneLineParser", "output_dir", "positive_int", "horizon", "seed", "add_executor_option", "executor_spec"]


class CLIError(Exception):
    """An error to report in one line (``roa: error: ...``, exit status 2)."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors become :class:`CLIError` (one line, exit status 2)."""

    def error(self, message):
        raise CLIError(message)


def output_dir(path: str) -> Path:
    """The directory ``--out path``, created if missing."""
    if not str(path).strip():
        raise CLIError("--out must name a directory, got an empty string")
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out {path!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    return out


def positive_int(name: str, v: int) -> int:
    """``v`` if it is at least 1, else a :class:`CLIError` naming the option ``name``."""
    from solvers.ode.checks import positive_int as check

    return check(name, v, CLIError)


def horizon(v: float | None, name: str = "--horizon") -> float | None:
    """``--horizon v`` [s] if it is None (the default) or a positive finite number, else a :class:`CLIError`."""
    if v is not None and not (math.isfinite(v) and v > 0):
        raise CLIError(f"{name} must be a positive number of seconds, got {v}")
    return v


def seed(v: int) -> int:
    """``--seed v`` if it is a non-negative integer, else a :class:`CLIError` naming it."""
    if v < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {v}")
    return v
def _executor_type(text: str):
    from ..executors import parse_executor

    try:
        return parse_executor(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_executor_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--executor local|processes[=N]|dask[=N|ADDRESS]`` (parsed to an ``ExecutorSpec``)."""
    from ..executors import EXECUTOR_HELP, ExecutorSpec

    parser.add_argument("--executor", type=_executor_type, default=ExecutorSpec("local"), help=EXECUTOR_HELP)


def executor_spec(args):
    """The parsed ``--executor`` of ``args`` (``local`` where the command has none)."""
    from ..executors import ExecutorSpec

    return getattr(args, "executor", None) or ExecutorSpec("local")
