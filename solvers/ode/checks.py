"""Checks of scalar arguments, one place for the whole of ``solvers``: the message names the argument.

A number field takes a number only: ``True`` is not 1 and ``"1.5"`` is not 1.5 (a TOML case
written ``kp = true`` or ``kp = "0.02"`` is refused, not read as 1.0 or 0.02).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["number", "positive_number", "positive_int", "read_text", "MAX_TEXT_BYTES"]

#: Largest text input read (a case, a network description, a scan) [bytes]: /dev/zero is a file too.
MAX_TEXT_BYTES = 64 * 1024 * 1024


def number(name: str, v, error=ValueError) -> float:
    """``v`` as a finite float; ``error`` naming ``name`` for a bool, a string, None or a non-finite value."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Real, np.floating, np.integer)):
        raise error(f"{name} must be a number, got {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise error(f"{name} must be finite, got {v!r}")
    return x


def positive_number(name: str, v, error=ValueError) -> float:
    """``v`` as a finite float > 0 (see :func:`number`)."""
    x = number(name, v, error)
    if x <= 0:
        raise error(f"{name} must be positive, got {x}")
    return x


def positive_int(name: str, v, error=ValueError) -> int:
    """``v`` as an int >= 1; ``error`` naming ``name`` otherwise (bools and floats included)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Integral, np.integer)) or v < 1:
        raise error(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def read_text(path, what: str, error=ValueError, *, max_bytes: int = MAX_TEXT_BYTES, latin1: bool = False) -> str:
    """The text of the file ``path`` (a ``what``: "case file", "scan file"), read at most ``max_bytes``.

    UTF-8 (a byte-order mark dropped); with ``latin1`` a file that is not UTF-8 is read as
    Latin-1, as European tools write it.  One-line ``error`` naming the file: unreadable,
    larger than ``max_bytes``, or not text.
    """
    from pathlib import Path

    p = Path(path)
    try:
        with p.open("rb") as fh:
            raw = fh.read(max_bytes + 1)  # never more
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror}") from None
    if len(raw) > max_bytes:
        raise error(f"{what} {p} is larger than {max_bytes // 1024} KiB: not a {what}")
    if b"\x00" in raw:  # valid UTF-8 and Latin-1 alike, but no text file holds it
        raise error(f"{what} {p} is not {'' if latin1 else 'UTF-8 '}text (a binary file?)")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        if latin1:
            return raw.decode("latin-1")
        raise error(f"{what} {p} is not UTF-8 text (a binary file?)") from None
