"""Checks of scalar arguments, one place for the whole of ``solvers``: the message names the argument.

A number field takes a number only: ``True`` is not 1 and ``"1.5"`` is not 1.5 (a TOML case
written ``kp = true`` or ``kp = "0.02"`` is refused, not read as 1.0 or 0.02).
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["number", "positive_number", "positive_int"]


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
