"""What every ``roa`` command shares: the one-line error, its parser, checks of options and paths."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["CLIError", "OneLineParser", "output_dir", "positive_int", "seed"]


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
    if v < 1:
        raise CLIError(f"{name} must be a positive integer, got {v}")
    return v


def seed(v: int) -> int:
    """``--seed v`` if it is a non-negative integer, else a :class:`CLIError` naming it."""
    if v < 0:
        raise CLIError(f"--seed must be a non-negative integer, got {v}")
    return v
