"""A domain box of analysis coordinates, with names and units: the one value type for a domain."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

__all__ = ["Box"]


def _vector(v, dim: int | None, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if dim is not None and a.shape != (dim,):
        raise ValueError(f"{name} must have {dim} entries, got {a.size}")
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a non-empty finite vector, got {a.tolist()}")
    return a



class Box:
    """A domain box ``[lower, upper]`` of analysis coordinates, with names and units.

    The one value type for a domain: the system's (:attr:`ODESystem.box`), the candidate pools'
    of the learning loop, and what the surrogate scales its inputs from (it reads ``.lower`` and
    ``.upper``, duck-typed, since the surrogate imports no solver).

    Parameters
    ----------
    lower, upper : array_like, shape (dim,)
        Bounds [coordinate units]; finite, ``upper > lower`` in every coordinate.
    names : sequence of str, optional
        Coordinate names (default ``x1 .. xn``).
    units : sequence of str, optional
        Coordinate units (default ``"-"``).
    dim : int, optional
        Expected dimension (checked).

    Raises
    ------
    ValueError
        Naming the bad field: a wrong length, a non-finite bound, ``upper <= lower``.
    """

    __slots__ = ("lower", "upper", "names", "units")

    def __init__(self, lower, upper, names: Sequence[str] | None = None, units: Sequence[str] | None = None,
                 *, dim: int | None = None) -> None:
        lo = _vector(lower, dim, "lower")
        hi = _vector(upper, lo.size, "upper")
        if np.any(hi <= lo):
            k = int(np.argmax(hi <= lo))
            if hi[k] == lo[k]:
                raise ValueError(
                    f"the box is flat in coordinate {k} (lower = upper = {lo[k]:g}; a box needs upper > lower): "
                    f"a region of attraction needs a box of full dimension; to study the plane x{k + 1} = "
                    f"{lo[k]:g}, give the box a width there and cut it with a slice "
                    "(surrogate.find_islands_through, surrogate.find_islands), or fix that coordinate inside f "
                    "and pose a system of one dimension less; for basin stability on a plane, give the box a "
                    "width there and draw the points from a flat box (a problem file's sample_lower and "
                    "sample_upper, solvers.load_problem)")
            raise ValueError(f"upper[{k}] = {hi[k]} must exceed lower[{k}] = {lo[k]} (a box needs upper > lower)")
        n = lo.size
        names = tuple(map(str, names)) if names is not None else tuple(f"x{i + 1}" for i in range(n))
        units = tuple(map(str, units)) if units is not None else ("-",) * n
        if len(names) != n or len(units) != n:
            raise ValueError(f"names and units must have {n} entries each")
        self.lower, self.upper, self.names, self.units = lo, hi, names, units

    @property
    def dim(self) -> int:
        return self.lower.size

    @property
    def width(self) -> np.ndarray:
        """``upper - lower`` [coordinate units]."""
        return self.upper - self.lower

    def contains(self, z: torch.Tensor) -> torch.Tensor:
        """Boolean ``(batch,)``: which rows of ``z`` (a ``(batch, dim)`` tensor) lie in the box."""
        lo = torch.as_tensor(self.lower, dtype=z.dtype)
        hi = torch.as_tensor(self.upper, dtype=z.dtype)
        return ((z >= lo) & (z <= hi)).all(dim=1)

    def check(self, z: torch.Tensor, name: str = "z") -> None:
        """Raise ``ValueError`` naming the first row of ``z`` outside the box."""
        inside = self.contains(z)
        if not bool(inside.all()):
            i = int(torch.nonzero(~inside)[0])
            raise ValueError(
                f"{name}[{i}] = {z[i].tolist()} lies outside the domain box "
                f"[{self.lower.tolist()}, {self.upper.tolist()}]"
            )

    def to_unit(self, z):
        """The affine map of the box onto ``[-1, 1]`` (numpy arrays or tensors)."""
        return (z - (self.upper + self.lower) / 2) * (2.0 / self.width)

    def from_unit(self, u):
        """The inverse of :meth:`to_unit`: ``[-1, 1]`` back to coordinates."""
        return u * (self.width / 2) + (self.upper + self.lower) / 2

    def __repr__(self) -> str:
        return f"Box(lower={self.lower.tolist()}, upper={self.upper.tolist()}, names={list(self.names)})"
