"""Attractors and their kinds: an equilibrium, a periodic orbit, a bounded aperiodic set, unbounded.

The kind of an attractor is read off one run's tail (:func:`kind_of`); docs/attractors.md says how.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from ..ode.system import DTYPE, ODESystem, period_shift
from .cells import Grid, cells_of

__all__ = ["Attractor", "KINDS", "PERIOD_TOL", "MIN_RETURNS", "SPIRAL", "MAX_SUBHARMONIC", "MAX_LOOPS", "kind_of",
           "attractor_from", "same_equilibrium", "unbounded_attractor"]

#: The kinds of attractor a run may end on.
KINDS = ("equilibrium", "periodic orbit", "bounded aperiodic", "unbounded")
#: A tail that moves less than this (box widths) rests at an equilibrium; stroboscopic points or
#: section returns that agree to it repeat (a periodic orbit).
PERIOD_TOL = 1e-3
#: Returns to its section that must agree before an autonomous run's tail counts as a periodic orbit.
MIN_RETURNS = 3
#: Returns to a section at which the flow's speed falls, extrapolated, below this share of its speed at
#: the first of them spiral into an equilibrium (they are not an orbit's).
SPIRAL = 0.1
#: Loops an autonomous orbit may make before it closes (its returns near its point, every k-th one).
MAX_LOOPS = 8
#: Stroboscopic periods tried for a periodic orbit of a forced system (``k T``, k = 1 .. this).
MAX_SUBHARMONIC = 16


@dataclass(frozen=True)
class Attractor:
    """One attractor of a system, as the runs met it.

    Attributes
    ----------
    name : str
        The template's name, ``"unbounded"`` (:data:`solvers.region.attractors.UNBOUNDED`), or
        ``"attractor k"`` for one found among the runs.
    kind : str
        One of :data:`KINDS`.
    period : float
        A periodic orbit's period [s] (``k`` times the forcing period for a forced system); NaN for
        the other kinds.
    point : ndarray, shape (dim,)
        A state on it: the equilibrium; for an orbit of a forced system its stroboscopic point at
        phase 0 that is first in lexicographic order (of an autonomous one, where its section
        cuts it); for an aperiodic set the last sample of the run it was read off; NaN for
        ``unbounded``.
    lower, upper : ndarray, shape (dim,)
        The extent of that run's tail [coordinate units] (NaN for ``unbounded``).
    cells : ndarray of int64
        The sorted hash keys of its cells (:mod:`solvers.region.cells`): those its template's or first
        run's path visits and those of the runs that reach it (empty for ``unbounded``).
    found : bool
        Found among the runs, not given as a template.
    same_as : str or None
        A template whose run reaches the attractor of an earlier one (as a template may at some value
        of a study's parameter): that one's name; it keeps its place in the list, with no cells and so
        no runs.
    """

    name: str
    kind: str
    period: float
    point: np.ndarray = field(repr=False)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    cells: np.ndarray = field(repr=False)
    found: bool = False
    same_as: str | None = None

    def describe(self) -> str:
        """The attractor in words: ``"periodic orbit, period 18.85 s"``."""
        if self.same_as is not None:
            return f"the attractor of template {self.same_as!r} (no runs of its own)"
        text = self.kind
        if math.isfinite(self.period):
            text += f", period {self.period:.6g} s"
        if self.kind != "unbounded":
            text += f", at {np.round(self.point, 4).tolist()}"
        return text


def kind_of(system: ODESystem, tail: np.ndarray, phase: np.ndarray, times: np.ndarray, grid: Grid):
    """(kind, period [s], point, arrived) of the attractor whose samples ``tail`` ``(m, dim)`` are: an
    equilibrium or a forced orbit read off their last half, an autonomous orbit off its last returns to a
    section (the first samples may still be arriving).  ``arrived``: the tail rests or repeats (not
    where it still spirals into an equilibrium, whose returns contract to a point the flow rests at)."""
    half = len(tail) // 2
    whole, whole_times, u_whole = tail, times, grid.units(tail)
    tail, phase, times, u = tail[half:], phase[half:], times[half:], u_whole[half:]
    per_u = grid.per / grid.width

    def offsets(a, b):
        d = a - b
        return d - period_shift(torch.as_tensor(d), torch.as_tensor(per_u)).numpy()

    if np.abs(offsets(u, u[-1:])).max() <= PERIOD_TOL:
        return "equilibrium", float("nan"), tail[-1], True
    T = system.forcing_period
    if T is not None:
        s = u[phase == 0]
        for k in range(1, min(MAX_SUBHARMONIC, len(s) // 2) + 1):
            if np.abs(offsets(s[k:], s[:-k])).max() <= PERIOD_TOL:
                pts = tail[phase == 0][-k:]
                return "periodic orbit", k * T, pts[np.lexsort(pts.T[::-1])[0]], True
        return "bounded aperiodic", float("nan"), tail[-1], False
    # an autonomous run: its returns to the section through its last sample, normal to the flow there,
    # placed by cubic Hermite interpolation of the samples (the flow's slopes at both ends)
    with torch.no_grad():
        f = system.vector_field(torch.as_tensor(whole, dtype=DTYPE)).numpy() / grid.width
    n = f[-1] / max(np.linalg.norm(f[-1]), 1e-300)
    u, times = u_whole, whole_times
    d = offsets(u, u[-1:])
    side = d @ n
    up = np.nonzero((side[:-1] < 0) & (side[1:] >= 0))[0]
    h = (times[up + 1] - times[up])[:, None]
    u0, step = d[up], offsets(u[up + 1], u[up])
    a1, a2, a3 = h * f[up], 3 * step - 2 * h * f[up] - h * f[up + 1], -2 * step + h * f[up] + h * f[up + 1]
    x = side[up] / (side[up] - side[up + 1])
    for _ in range(4):  # Newton on the section's side along the cubic
        g = ((((a3 * x[:, None] + a2) * x[:, None] + a1) * x[:, None] + u0) @ n)
        dg = (((3 * a3 * x[:, None] + 2 * a2) * x[:, None] + a1) @ n)
        x = np.clip(x - g / np.where(dg != 0, dg, 1.0), 0.0, 1.0)
    pts = ((a3 * x[:, None] + a2) * x[:, None] + a1) * x[:, None] + u0
    near = np.linalg.norm(pts, axis=1) < 0.1
    up, x, pts = up[near], x[near], pts[near]
    t_cross = times[up] + x * (times[up + 1] - times[up])
    # an orbit that loops k times before it closes returns near its own point every k-th time: the
    # last returns agree with those k before them (the speed test below reads the loop's own returns)
    for k in range(1, MAX_LOOPS + 1):
        if len(up) < (MIN_RETURNS - 1) * k + 1:
            break
        last = np.arange(len(up) - 1 - (MIN_RETURNS - 1) * k, len(up), k)  # MIN_RETURNS returns k apart
        if np.abs(pts[last[1:]] - pts[last[:-1]]).max() > PERIOD_TOL:
            continue
        # returns where the flow's speed falls towards 0 (geometrically: s_k = S + c q^k, S extrapolated
        # from three) spiral into an equilibrium, however close they come to each other
        sel = last[-3:]
        speed = np.linalg.norm(f[up[sel]] + x[sel, None] * (f[up[sel] + 1] - f[up[sel]]), axis=1)
        d1, d2 = speed[1] - speed[0], speed[2] - speed[1]
        if d1 < 0 and d2 < 0 and d2 > d1:
            q = d2 / d1
            if speed[2] + d2 * q / (1 - q) < SPIRAL * speed[0]:
                return "equilibrium", float("nan"), tail[-1], False
        return "periodic orbit", float(np.mean(np.diff(t_cross[last]))), tail[-1], True
    return "bounded aperiodic", float("nan"), tail[-1], False


def attractor_from(name, system, tail, phase, times, grid, keys, found) -> Attractor:
    kind, period, point = kind_of(system, tail, phase, times, grid)[:3]
    point = grid.lower + grid.units(np.asarray(point, dtype=np.float64)) * grid.width  # periodic ones wrapped
    return Attractor(name=name, kind=kind, period=period, point=point,
                     lower=tail.min(0), upper=tail.max(0), cells=cells_of(keys), found=found)


def same_equilibrium(a: Attractor, attractors: list, grid: Grid) -> int:
    """The index of a listed equilibrium within one cell of equilibrium ``a`` (box widths, periodic
    coordinates wrapped), or -1: runs that come to rest at one point from both sides of a cell's
    face fill cells that share no key."""
    if a.kind != "equilibrium":
        return -1
    per = grid.per / grid.width
    for i, b in enumerate(attractors):
        if b.kind == "equilibrium":
            d = (a.point - b.point) / grid.width
            d -= period_shift(torch.as_tensor(d), torch.as_tensor(per)).numpy()
            if np.abs(d).max() <= 1.0 / grid.resolution:
                return i
    return -1


def unbounded_attractor(name: str, dim: int) -> Attractor:
    nan = np.full(dim, np.nan)
    return Attractor(name=name, kind="unbounded", period=float("nan"), point=nan, lower=nan, upper=nan,
                     cells=np.zeros(0, dtype=np.int64))
