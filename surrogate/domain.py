"""The domain box as the surrogate side reads it: validated bounds from a box or from arrays.

The box type itself is :class:`solvers.Box`; the surrogate imports no solver, so it reads any
object with ``.lower`` and ``.upper`` (a ``Box``, an ``ODESystem``, a fitted model) or plain
arrays, here, once, for the estimator and the slices alike.  :func:`network_inputs` maps points onto
what the networks read: the box onto ``[-1, 1]``, a periodic coordinate onto the sine and cosine
of its phase, and, where asked, Fourier features of those.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["as_vector", "as_box", "domain_of", "as_periodic", "points_in_box", "to_unit_box", "network_inputs",
           "n_network_inputs", "look_ahead", "look_ahead_begin", "look_ahead_advance", "far_state", "Inputs",
           "MAX_OCTAVES", "OUT_OF_DOMAIN", "FAR", "FAR_STATE", "BoxPoints",
           "OutOfDomainWarning", "periodic_phases"]

#: The most octaves of Fourier features (:func:`network_inputs`): 2^16 pi x keeps 7 bits of a float32 x.
MAX_OCTAVES = 16
#: What to do with points outside the box: warn with the count, raise ``ValueError``, nothing.
OUT_OF_DOMAIN = ("warn", "raise", "ignore")


def as_vector(v, name: str, dim: int | None = None) -> np.ndarray:
    """``v`` as a finite, non-empty float64 vector (of ``dim`` entries when given).

    Raises
    ------
    ValueError
        Naming ``name``: not numbers, the wrong length, empty, or not finite.
    """
    try:
        a = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a vector of numbers, got {v!r}") from None
    if dim is not None and a.size != dim:
        raise ValueError(f"{name} must have {dim} entries (one per coordinate), got {a.size}")
    if a.size == 0:
        raise ValueError(f"{name} must not be empty")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def as_box(box=None, *, lower=None, upper=None) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(lower, upper)`` [coordinate units] of a domain box.

    Parameters
    ----------
    box : object with ``.lower`` and ``.upper``, optional
        A :class:`solvers.Box`, a system or anything alike.
    lower, upper : array_like, shape (dim,), optional
        Explicit bounds; each overrides the one of ``box``.

    Raises
    ------
    ValueError
        If a bound is missing or bad, or ``upper <= lower`` somewhere.
    """
    lo = lower if lower is not None else getattr(box, "lower", None)
    hi = upper if upper is not None else getattr(box, "upper", None)
    if lo is None or hi is None:
        raise ValueError("a domain box needs lower and upper bounds (a Box, a system, or lower=..., upper=...)")
    lo = as_vector(lo, "lower")
    hi = as_vector(hi, "upper", lo.size)
    if np.any(hi <= lo):
        k = int(np.argmax(hi <= lo))
        raise ValueError(f"upper[{k}] = {hi[k]} must exceed lower[{k}] = {lo[k]}")
    return lo, hi


def points_in_box(z, name: str, lower: torch.Tensor, upper: torch.Tensor, mode: str,
                  warning=UserWarning, stacklevel: int = 2) -> torch.Tensor:
    """Validate query points ``z``; return them as a ``(batch, dim)`` float64 tensor.

    No copy where the input already is one (a float64 numpy array or CPU tensor).  Points
    outside ``[lower, upper]`` (float64 tensors, shape ``(dim,)``) are met by ``mode``, one of
    :data:`OUT_OF_DOMAIN` (a ``warning`` with the count, ``ValueError``, or nothing).

    Raises
    ------
    ValueError
        For non-numeric input, a wrong shape, no points, a non-finite entry (named), points
        outside the box with ``mode="raise"``, or an unknown ``mode`` when points are outside.
    """
    if isinstance(z, torch.Tensor):
        t = z.detach()
        if t.dtype != torch.float64:
            if t.is_complex() or t.dtype == torch.bool:
                raise ValueError(f"{name} must be real numbers, got dtype {t.dtype}")
            t = t.to(torch.float64)
        if t.device.type != "cpu":
            t = t.cpu()
    elif type(z) is np.ndarray and z.dtype == np.float64:
        t = torch.from_numpy(z if z.flags.writeable else z.copy())
    else:
        try:
            a = np.asarray(z, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be numeric, got {type(z).__name__}: {exc}") from None
        t = torch.from_numpy(a)
    dim = lower.shape[0]
    if t.ndim == 1:
        t = t.unsqueeze(0)
    if t.ndim != 2 or t.shape[1] != dim:
        raise ValueError(f"{name} must have shape (batch, {dim}) or ({dim},), got {tuple(t.shape)}")
    if t.shape[0] == 0:
        raise ValueError(f"{name} holds no points")
    inside = ((t >= lower) & (t <= upper)).all(1)
    if not bool(inside.all()):  # NaN compares False, so finiteness is checked only here
        bad = ~torch.isfinite(t)
        if bool(bad.any()):
            row, col = (int(i) for i in torch.nonzero(bad)[0])
            raise ValueError(f"{name}[{row}, {col}] is {t[row, col].item()}: points must be finite")
        if mode not in OUT_OF_DOMAIN:
            raise ValueError(f"out_of_domain must be one of {OUT_OF_DOMAIN}, got {mode!r}")
        if mode != "ignore":
            n_out = int((~inside).sum())
            i = int(torch.nonzero(~inside)[0])
            msg = (
                f"{n_out} of {t.shape[0]} points in {name} lie outside the domain box "
                f"[{lower.tolist()}, {upper.tolist()}] (first: {name}[{i}] = "
                f"{t[i].tolist()}); the surrogate extrapolates there"
            )
            if mode == "raise":
                raise ValueError(msg)
            warnings.warn(msg, warning, stacklevel=stacklevel)
    return t


#: Largest scaled coordinate the ensemble sees [box half-widths] (:func:`to_unit_box`).
FAR = 1e6


class OutOfDomainWarning(UserWarning):
    """Query points outside the domain box: the surrogate extrapolates there."""


class BoxPoints:
    """:meth:`_points` of a model whose box is ``_lo_t``, ``_hi_t`` and whose policy is ``out_of_domain``
    (the stability and the basin surrogates)."""

    def _points(self, z, name: str, out_of_domain: str | None) -> torch.Tensor:
        """Validate ``z``; return it as a ``(batch, dim)`` float64 tensor (no copy if possible)."""
        if out_of_domain is not None and out_of_domain not in OUT_OF_DOMAIN:
            raise ValueError(f"out_of_domain must be one of {OUT_OF_DOMAIN}, got {out_of_domain!r}")
        mode = self.out_of_domain if out_of_domain is None else out_of_domain
        return points_in_box(z, name, self._lo_t, self._hi_t, mode, OutOfDomainWarning, stacklevel=4)


def to_unit_box(t, center, inv_half):
    """Affine map of a box (``center``, ``1 / half-width``) onto ``[-1, 1]``, returned as float32.

    Scaled values are clipped to +-:data:`FAR` half-widths first: a finite point far outside the
    box (beyond float32's 3.4e38) would otherwise become inf and its probability NaN.
    """
    return ((t - center) * inv_half).clamp_(-FAR, FAR).to(torch.float32)


def domain_of(system, lower=None, upper=None, names=None, units=None) -> tuple:
    """A model's domain: ``(lower, upper, names, units)`` from ``system`` and the explicit overrides.

    ``lower``/``upper`` as :func:`as_box`; ``names`` default the system's, else ``x1..xn``;
    ``units`` the system's, else ``"-"``.

    Raises
    ------
    ValueError
        Without a box, when the box's length differs from ``system.dim``, or when names or units
        do not have one entry per coordinate.
    """
    if getattr(system, "lower", None) is None and lower is None or (
            getattr(system, "upper", None) is None and upper is None):
        raise ValueError("StabilitySurrogate needs a domain box: pass system=... (with .lower/.upper) "
                         "or lower=... and upper=...")
    lo, hi = as_box(system, lower=lower, upper=upper)
    dim = lo.size
    if system is not None and getattr(system, "dim", dim) != dim:
        raise ValueError(f"the domain box has {dim} entries but system.dim = {system.dim}")
    names = names if names is not None else getattr(system, "names", None)
    units = units if units is not None else getattr(system, "units", None)
    names = tuple(names) if names is not None else tuple(f"x{i + 1}" for i in range(dim))
    units = tuple(units) if units is not None else ("-",) * dim
    if len(names) != dim or len(units) != dim:
        raise ValueError(f"names and units must have {dim} entries each, got {len(names)} and {len(units)}")
    return lo, hi, tuple(map(str, names)), tuple(map(str, units))


def as_periodic(periodic, dim: int) -> dict[int, float]:
    """``periodic`` as ``{coordinate index: period [coordinate units]}``, checked.

    Keys may be integers or their strings (a saved model's JSON).

    Raises
    ------
    ValueError
        Naming the entry: not a mapping, an index outside ``0..dim-1``, a period that is not a
        positive finite number.
    """
    if periodic is None:
        return {}
    try:
        items = list(dict(periodic).items())
    except (TypeError, ValueError):
        raise ValueError(f"periodic must map coordinate indices to periods, got {periodic!r}") from None
    out = {}
    for k, v in items:
        try:
            i = int(k)
            ok = str(k).strip().lstrip("-").isdigit() and not isinstance(k, bool)
        except (TypeError, ValueError):
            ok = False
        if not ok or not 0 <= i < dim:
            raise ValueError(f"periodic: {k!r} is not a coordinate index in 0..{dim - 1}")
        try:
            p = float(v)
        except (TypeError, ValueError):
            p = float("nan")
        if not (math.isfinite(p) and p > 0):
            raise ValueError(f"periodic: the period of coordinate {i} must be a positive number, got {v!r}")
        out[i] = p
    return out


def periodic_phases(periodic: dict[int, float]) -> tuple[torch.Tensor, torch.Tensor]:
    """The periodic coordinates' indices (sorted) and the frequencies [rad per coordinate unit] that turn
    each into its phase, ``2 pi / period``, as :func:`network_inputs` takes them."""
    keys = sorted(periodic)
    return (torch.tensor(keys, dtype=torch.long),
            torch.tensor([2 * math.pi / periodic[k] for k in keys], dtype=torch.float64))


def network_inputs(t: torch.Tensor, center: torch.Tensor, inv_half: torch.Tensor, periodic_index: torch.Tensor,
                   frequency: torch.Tensor, octaves: int = 0) -> torch.Tensor:
    """The networks' float32 inputs: :func:`to_unit_box`, with each periodic coordinate as the sine of its
    phase (``frequency`` [rad per coordinate unit] times it) in its own column and the cosine appended;
    with ``octaves`` K, every one of those columns ``x`` also as ``sin(2^k pi x)`` and ``cos(2^k pi x)``,
    ``k < K`` (Fourier features), appended in that order (:func:`n_network_inputs` columns in all)."""
    x = to_unit_box(t, center, inv_half)
    if len(periodic_index):
        phase = t[:, periodic_index].to(torch.float64) * frequency
        x[:, periodic_index] = torch.sin(phase).to(x.dtype)
        x = torch.cat([x, torch.cos(phase).to(x.dtype)], dim=1)
    if octaves:
        xw = (x.unsqueeze(2) * (math.pi * 2.0 ** torch.arange(int(octaves), dtype=x.dtype))).flatten(1)
        x = torch.cat([x, torch.sin(xw), torch.cos(xw)], dim=1)
    return x


#: Where a look ahead whose flow overflowed puts the state: far outside any box (then clamped).
FAR_STATE = 1e300


def _require_system(system, lookahead) -> None:
    if system is None:
        raise ValueError(f"this model reads the state after {lookahead[0]:g} s of its system's flow "
                         "(lookahead): give the system, StabilitySurrogate.load(path, system=...)")


def look_ahead_begin(system, t: torch.Tensor, lookahead: tuple[float, int]):
    """The rows of points ``t`` at the start of the look ahead ``(duration [s], steps)``: the system's
    ``lookahead_begin``, a state :func:`look_ahead_advance` takes on."""
    _require_system(system, lookahead)
    with torch.inference_mode():
        return system.lookahead_begin(t)


def look_ahead_advance(system, state, lookahead: tuple[float, int], to_step: int, chunk: int):
    """``state`` taken on to ``to_step`` of the look ahead's RK4 steps by the system's ``lookahead_advance``,
    ``chunk`` rows a call (fewer where the system's ``lookahead_rows`` says so: at d = 8 and 12 a smaller
    batch keeps a step's operations in cache); each row's state is that of one call on all rows."""
    _require_system(system, lookahead)
    step = max(1, min(int(chunk), int(getattr(system, "lookahead_rows", chunk))))
    n = state.x.shape[0]
    with torch.inference_mode():  # no autograd records: less of a small call's per-operation cost
        if n <= step:
            return system.lookahead_advance(state, *lookahead, to_step)
        return type(state).cat([system.lookahead_advance(state.take(slice(i, i + step)), *lookahead, to_step)
                                for i in range(0, n, step)])


def far_state(x: torch.Tensor) -> torch.Tensor:
    """Look-ahead states with a flow that overflowed put at :data:`FAR_STATE` (far outside any box)
    instead of inf or NaN; a normal tensor (trainable), not an inference-mode one."""
    return torch.nan_to_num(x, nan=FAR_STATE, posinf=FAR_STATE, neginf=-FAR_STATE)


def look_ahead(system, t: torch.Tensor, lookahead: tuple[float, int], chunk: int) -> torch.Tensor:
    """The integration states ``system.lookahead_state`` gives after ``lookahead = (duration [s], steps)``
    from the rows of ``t`` (:func:`look_ahead_advance`, to the end), through :func:`far_state`."""
    state = look_ahead_begin(system, t, lookahead)
    return far_state(look_ahead_advance(system, state, lookahead, system.lookahead_total_steps(*lookahead), chunk).x)


@dataclass(frozen=True)
class Inputs:
    """What a model's networks read of its points, whole or part way along its look ahead.

    The plain point (a screen of 0 steps, :meth:`plain`); the integration state after some of the
    look ahead's RK4 steps (the other screens, :meth:`begin`, :meth:`advance`, :meth:`at`); the state
    after all of them (the model, :meth:`at` with the model's octaves, or :meth:`model`).

    Attributes
    ----------
    system : ODESystem or None
        The flow of the look ahead (None: a model without one).
    lookahead : (float, int) or None
        ``(duration [s], steps)``.
    chunk : int
        Rows per look-ahead call at most (:func:`look_ahead_advance`).
    point, state : (torch.Tensor, torch.Tensor)
        ``(centre, 2 / width)`` of the point box and of the integration states' box (the same
        without a look ahead), float64.
    periodic : (torch.Tensor, torch.Tensor)
        :func:`periodic_phases` of the periodic coordinates.
    octaves : int
        The model's Fourier octaves.
    """

    system: object
    lookahead: tuple | None
    chunk: int
    point: tuple
    state: tuple
    periodic: tuple
    octaves: int

    @property
    def total(self) -> int:
        """RK4 steps of the whole look ahead (0 without one)."""
        return 0 if self.lookahead is None else int(self.system.lookahead_total_steps(*self.lookahead))

    def plain(self, t: torch.Tensor) -> torch.Tensor:
        """float32 inputs of the plain points ``t``: the box onto ``[-1, 1]``, no Fourier features."""
        return network_inputs(t, *self.point, *self.periodic, 0)

    def begin(self, t: torch.Tensor):
        """The points ``t`` at the look ahead's start (:func:`look_ahead_begin`)."""
        return look_ahead_begin(self.system, t, self.lookahead)

    def advance(self, state, to_step: int):
        """``state`` taken on to ``to_step`` of the look ahead's steps (:func:`look_ahead_advance`)."""
        return look_ahead_advance(self.system, state, self.lookahead, int(to_step), self.chunk)

    def at(self, x: torch.Tensor, octaves: int = 0) -> torch.Tensor:
        """float32 inputs of look-ahead states ``x`` (:func:`far_state`, the states' box onto ``[-1, 1]``)."""
        return network_inputs(far_state(x), *self.state, *self.periodic, octaves)

    def model(self, t: torch.Tensor) -> torch.Tensor:
        """The model's float32 inputs of the points ``t``: of the state after the whole look ahead where
        it has one, of the point itself otherwise, with its octaves."""
        if self.lookahead is None:
            return network_inputs(t, *self.state, *self.periodic, self.octaves)
        return network_inputs(look_ahead(self.system, t, self.lookahead, self.chunk), *self.state, *self.periodic,
                              self.octaves)


def n_network_inputs(dim: int, n_periodic: int, octaves: int = 0) -> int:
    """Columns of :func:`network_inputs` for ``dim`` coordinates, ``n_periodic`` of them periodic."""
    return (int(dim) + int(n_periodic)) * (1 + 2 * int(octaves))
