"""Batched dynamical systems in analysis coordinates, with a domain box.

An :class:`ODESystem` is what every algorithm of the project works on: the integrator, the
Lyapunov initial region, reverse-time TLRoA, labels, the surrogate and the slices.  Its public
face speaks *analysis coordinates* ``z`` (``(batch, dim)`` float64); the state it integrates is
private to it, and :meth:`ODESystem.to_state` / :meth:`ODESystem.to_z` are the one place that
converts between the two.  For a user system both are the identity; the converter plant
(:mod:`solvers.plant`) integrates ``(theta, zeta)`` while its users see ``(theta, w)``.

Systems may be *staged*: their inputs change at switching instants (a fault, its clearing, the
end of a current ramp).  Stage ``k`` covers ``[s_{k-1}, s_k)`` with ``s_{-1} = -inf`` and
``s_{K-1} = +inf``; the integrator tracks each sample's stage and lands exactly on every switch.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence

import numpy as np
import torch

DTYPE = torch.float64

__all__ = ["ODESystem", "as_batch", "DTYPE"]


def as_batch(z, dim: int, name: str = "z") -> torch.Tensor:
    """Validate points and return them as a ``(batch, dim)`` float64 tensor.

    Parameters
    ----------
    z : array_like or torch.Tensor
        One point ``(dim,)`` or a batch ``(batch, dim)``.
    dim : int
        Expected number of coordinates.
    name : str
        Name used in error messages.

    Raises
    ------
    ValueError
        If the shape is wrong or any entry is NaN or infinite.
    """
    if isinstance(z, torch.Tensor):
        t = z.detach().to(DTYPE)
    else:
        try:
            t = torch.as_tensor(np.asarray(z, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be numeric, got {type(z).__name__}: {exc}") from None
    if t.ndim == 1:
        t = t.unsqueeze(0)
    if t.ndim != 2 or t.shape[1] != dim:
        raise ValueError(
            f"{name} must have shape (batch, {dim}) or ({dim},), got {tuple(t.shape)}"
        )
    bad = ~torch.isfinite(t)
    if bad.any():
        row, col = (int(i) for i in torch.nonzero(bad)[0])
        raise ValueError(f"{name}[{row}, {col}] is {t[row, col].item()}: points must be finite")
    return t


def _vector(v, dim: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (dim,):
        raise ValueError(f"{name} must have {dim} entries, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


class ODESystem:
    """Batched dynamics ``dx/dt = f(t, x)`` with an equilibrium and a domain box.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt`` on torch float64 tensors: ``t`` of shape ``(batch,)`` [s], ``x`` and
        the result of shape ``(batch, dim)``.  It must be vectorised over the batch and must not
        mix samples.
    dim : int
        State dimension.
    equilibrium : array_like, shape (dim,)
        The equilibrium whose region of attraction is studied.
    lower, upper : array_like, shape (dim,)
        Domain box for sampling, slices and the surrogate's input scaling.
    names : sequence of str, optional
        Coordinate names (default ``x1 .. xn``).
    units : sequence of str, optional
        Coordinate units, used on plot axes (default ``"-"``).
    escape : (array_like, array_like), optional
        Box outside which a trajectory counts as diverged and stops early.  Default: the domain
        widened by its own width on each side.
    name : str
        A short name for reports.
    """

    def __init__(
        self,
        f: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
        dim: int,
        equilibrium,
        lower,
        upper,
        names: Sequence[str] | None = None,
        units: Sequence[str] | None = None,
        *,
        escape=None,
        name: str = "system",
    ) -> None:
        if not callable(f):
            raise ValueError("f must be callable as f(t, x)")
        if int(dim) != dim or dim < 1:
            raise ValueError(f"dim must be a positive integer, got {dim!r}")
        self._f = f
        self.name = str(name)
        self._set_geometry(int(dim), equilibrium, lower, upper, names, units, escape)

    # ------------------------------------------------------------------ geometry
    def _set_geometry(self, dim, equilibrium, lower, upper, names, units, escape) -> None:
        self.dim = dim
        self.z0 = _vector(equilibrium, dim, "equilibrium")
        self.lower = _vector(lower, dim, "lower")
        self.upper = _vector(upper, dim, "upper")
        if np.any(self.upper <= self.lower):
            k = int(np.argmax(self.upper <= self.lower))
            raise ValueError(f"upper[{k}] = {self.upper[k]} must exceed lower[{k}] = {self.lower[k]}")
        if np.any(self.z0 < self.lower) or np.any(self.z0 > self.upper):
            raise ValueError(f"equilibrium {self.z0.tolist()} lies outside the domain box")
        self.names = tuple(names) if names is not None else tuple(f"x{i + 1}" for i in range(dim))
        self.units = tuple(units) if units is not None else ("-",) * dim
        if len(self.names) != dim or len(self.units) != dim:
            raise ValueError(f"names and units must have {dim} entries each")
        if escape is None:
            width = self.upper - self.lower
            self.escape_lower, self.escape_upper = self.lower - width, self.upper + width
        else:
            self.escape_lower = np.asarray(escape[0], dtype=np.float64).reshape(dim)
            self.escape_upper = np.asarray(escape[1], dtype=np.float64).reshape(dim)
            if np.isnan(self.escape_lower).any() or np.isnan(self.escape_upper).any():
                raise ValueError("the escape box must not contain NaN (use +-inf for no bound)")
            if np.any(self.escape_lower > self.lower) or np.any(self.escape_upper < self.upper):
                raise ValueError("the escape box must contain the domain box")

    @property
    def equilibrium(self) -> np.ndarray:
        """The equilibrium in analysis coordinates, shape ``(dim,)``."""
        return self.z0.copy()

    @property
    def labels(self) -> tuple[str, ...]:
        """Axis labels ``"name [unit]"``."""
        return tuple(f"{n} [{u}]" for n, u in zip(self.names, self.units))

    def describe(self) -> dict:
        """JSON-able description that identifies the system (hashed by :attr:`fingerprint`)."""
        f = self._f
        code = getattr(f, "__code__", None)
        return {
            "kind": "ODESystem",
            "name": self.name,
            "f": f"{getattr(f, '__module__', '?')}.{getattr(f, '__qualname__', type(f).__name__)}",
            "code": hashlib.sha256(code.co_code).hexdigest() if code is not None else None,
            "dim": self.dim,
            "equilibrium": self.z0.tolist(),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "names": list(self.names),
        }

    @property
    def fingerprint(self) -> str:
        """SHA-256 of :meth:`describe`, to check that a model or dataset belongs to this system."""
        blob = json.dumps(self.describe(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def in_domain(self, z: torch.Tensor) -> torch.Tensor:
        """Boolean ``(batch,)``: which points lie inside the domain box."""
        lo = torch.as_tensor(self.lower, dtype=z.dtype)
        hi = torch.as_tensor(self.upper, dtype=z.dtype)
        return ((z >= lo) & (z <= hi)).all(dim=1)

    # ------------------------------------------------------------------ points
    def check_z(self, z, name: str = "z") -> torch.Tensor:
        """Validate analysis-coordinate points; return a ``(batch, dim)`` float64 tensor."""
        return as_batch(z, self.dim, name)

    def is_state(self, z: torch.Tensor) -> torch.Tensor:
        """Boolean ``(batch,)``: which rows are valid states (finite here)."""
        return torch.isfinite(z).all(dim=1)

    def check_domain(self, z: torch.Tensor, name: str = "z") -> None:
        """Raise ``ValueError`` naming the first point outside the domain box."""
        inside = self.in_domain(z)
        if not bool(inside.all()):
            i = int(torch.nonzero(~inside)[0])
            raise ValueError(
                f"{name}[{i}] = {z[i].tolist()} lies outside the domain box "
                f"[{self.lower.tolist()}, {self.upper.tolist()}]"
            )

    # ------------------------------------------------------------------ integration interface
    # These four are the integrator's view; users work with z.
    n_stages: int = 1
    switch_times: tuple[float, ...] = ()

    @property
    def state_dim(self) -> int:
        """Dimension of the integration state."""
        return self.dim

    def to_state(self, z: torch.Tensor, t: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Map analysis coordinates to the integration state (identity here)."""
        return z

    def to_z(self, x: torch.Tensor, t: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Map the integration state to analysis coordinates (identity here)."""
        return x

    def rhs(self, t: torch.Tensor, x: torch.Tensor, stage: torch.Tensor) -> torch.Tensor:
        """Right-hand side on the integration state; ``stage`` is each sample's stage index."""
        return self._f(t, x)

    def label_events(self, ellipsoid, horizon: float) -> tuple:
        """Terminal events that prove a trajectory will *not* enter ``ellipsoid`` by ``horizon``.

        None for a general system (divergence is caught by the escape box); a system that knows
        more about its dynamics (periodic angles, bounded speeds) returns early exits here.
        """
        return ()

    def jump(self, x: torch.Tensor, t: torch.Tensor, old: torch.Tensor, new: torch.Tensor) -> torch.Tensor:
        """Map the integration state across a switch from stage ``old`` to ``new`` (identity here)."""
        return x

    def vector_field(self, z: torch.Tensor, t: float = 0.0) -> torch.Tensor:
        """dz/dt in analysis coordinates, in the last (final) stage, for Jacobians and dV/dt.

        Parameters
        ----------
        z : torch.Tensor, shape (batch, dim)
            Points in analysis coordinates.
        t : float
            Time [s] (only systems with explicit time dependence use it).
        """
        tt = torch.full((z.shape[0],), float(t), dtype=DTYPE)
        st = torch.full((z.shape[0],), self.n_stages - 1, dtype=torch.long)
        x = self.to_state(z, tt, st)
        dx = self.rhs(tt, x, st)
        return torch.func.jvp(lambda xx: self.to_z(xx, tt, st), (x,), (dx,))[1]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim}, fingerprint={self.fingerprint})"
