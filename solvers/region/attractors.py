"""Which attractor each state reaches: labels of several classes by forward simulation.

The settle labels (:mod:`solvers.region.labels`) ask one question: does the run enter the initial
region around *the* equilibrium?  A system may hold several attractors (equilibria, periodic
orbits, bounded aperiodic sets), or none that is an equilibrium (a periodically forced
oscillator); :func:`attractor_labels` names the one each run ends on.

How a run's end is named, one mechanism for every kind of attractor:

* Each run goes to ``horizon`` and is sampled on its *tail*, the times after ``transient``: at
  ``samples`` equal intervals, or, where the system declares a ``forcing_period``, at ``phases``
  fixed phases of every period of the forcing (its stroboscopic maps).
* Every tail sample falls in a *cell* of a grid over the domain box, ``resolution`` cells per
  coordinate, the forcing's phase a further coordinate; a periodic coordinate wraps.  An
  attractor is stored as the set of cells its samples occupy (the recurrence grid of
  Attractors.jl's mapping, kept as a sparse set).
* A run reaches attractor A where at least ``match`` of its tail samples lie in A's cells.
  Known attractors come from *templates*: a name and an initial point whose run reaches it (a
  state on it, the equilibrium itself, or any state of its basin, as pybasin and bSTAB pose
  them).  A run that joins an attractor adds its cells to it, and the runs are matched again until
  none joins, so that a chaotic set's cells, which one tail covers only in part, fill in.  Runs
  that reach no known attractor are grouped alike: the first one's cells seed a found attractor,
  grown by the same rule; then the next.
* A run that leaves the escape box is ``unbounded``; one that ends for a numerical reason (the step
  limit, a step below its floor, a non-finite state) is undecided (index -1).

An attractor's kind is read off one run's tail (its template's, or its first run's):
an *equilibrium* where the tail does not move (by :data:`PERIOD_TOL` box widths); a *periodic
orbit* where the stroboscopic points repeat after ``k`` forcing periods (period ``k T``), or where
an autonomous run's returns to a section through its last point agree (period: their mean
spacing); otherwise a *bounded aperiodic* set (chaotic or quasi-periodic).

What it assumes: the tail has reached the attractor (``transient`` long enough), the attractors are
farther apart than a cell, and a template's tail covers its attractor's cells.  A run still
converging at ``transient`` matches only with its samples that have arrived; one that matches no
attractor by ``match`` seeds a found attractor of its own, so ``AttractorLabels.attractors``
then lists more than the system holds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import torch

from ..ode.checks import positive_int, positive_number
from ..ode.integrator import integrate
from ..ode.parallel import DEFAULT_RETRIES, check_executor, run_batches
from ..ode.status import Status, numerical
from ..ode.system import DTYPE, ODESystem, period_shift
from .cells import PAD, Grid, assign, cells_of, discover, pad, shares

__all__ = ["Attractor", "AttractorLabels", "attractor_labels", "KINDS", "UNBOUNDED", "PERIOD_TOL",
           "MIN_RETURNS"]

#: The kinds of attractor a run may end on.
KINDS = ("equilibrium", "periodic orbit", "bounded aperiodic", "unbounded")
#: The name of the class of runs that leave the escape box (unless a template that escapes names it).
UNBOUNDED = "unbounded"
#: A tail that moves less than this (box widths) rests at an equilibrium; stroboscopic points or
#: section returns that agree to it repeat (a periodic orbit).
PERIOD_TOL = 1e-3
#: Returns to its section that must agree before an autonomous run's tail counts as a periodic orbit.
MIN_RETURNS = 3
#: A run has arrived at a template's equilibrium or periodic orbit (and stops early) where this share of
#: the cells it visits over a whole window lies in that template's cells (an autonomous orbit's path,
#: sampled at other points of it, may graze a neighbouring cell).
ARRIVED = 0.95
#: Returns to a section at which the flow's speed falls, extrapolated, below this share of its speed at
#: the first of them spiral into an equilibrium (they are not an orbit's).
SPIRAL = 0.1
#: Stroboscopic periods tried for a periodic orbit of a forced system (``k T``, k = 1 .. this).
MAX_SUBHARMONIC = 16
#: Rows per integration batch.
BATCH_ROWS = 4096

@dataclass(frozen=True)
class Attractor:
    """One attractor of a system, as the runs met it.

    Attributes
    ----------
    name : str
        The template's name, :data:`UNBOUNDED`, or ``"attractor k"`` for one found among the runs.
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
        The sorted hash keys of the cells its samples occupy (empty for ``unbounded``).
    found : bool
        Found among the runs, not given as a template.
    """

    name: str
    kind: str
    period: float
    point: np.ndarray = field(repr=False)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    cells: np.ndarray = field(repr=False)
    found: bool = False

    def describe(self) -> str:
        """The attractor in words: ``"periodic orbit, period 18.85 s"``."""
        text = self.kind
        if math.isfinite(self.period):
            text += f", period {self.period:.6g} s"
        if self.kind != "unbounded":
            text += f", at {np.round(self.point, 4).tolist()}"
        return text


@dataclass
class AttractorLabels:
    """Which attractor each point's run ends on (:func:`attractor_labels`).

    Attributes
    ----------
    z : ndarray, shape (n, dim)
        The initial points.
    attractor : ndarray of int, shape (n,)
        Each point's index into :attr:`attractors`; -1 where the run ended for a numerical reason.
    attractors : tuple of Attractor
        The templates' attractors in their order, :data:`UNBOUNDED` where no template names it,
        then the found ones by the order of their first run.
    status : ndarray of int8, shape (n,)
        The integrator's :class:`~solvers.ode.status.Status` of each run.
    share : ndarray, shape (n,)
        The share of each run's tail samples in its attractor's cells (0 for ``unbounded`` and
        undecided runs).
    settings : dict
        What produced the labels: the system's fingerprint, horizon, transient, sampling,
        resolution, match, tolerances.
    """

    z: np.ndarray
    attractor: np.ndarray
    attractors: tuple
    status: np.ndarray
    share: np.ndarray
    settings: dict

    def __len__(self) -> int:
        return len(self.attractor)

    @property
    def names(self) -> np.ndarray:
        """Each point's attractor by name, ``"undecided"`` where the run decided none."""
        names = np.array([a.name for a in self.attractors] + ["undecided"], dtype=object)
        return names[np.where(self.attractor >= 0, self.attractor, len(self.attractors))]

    def counts(self) -> dict[str, int]:
        """Runs per attractor name (and ``"undecided"``), in the order of :attr:`attractors`."""
        n = np.bincount(np.where(self.attractor >= 0, self.attractor, len(self.attractors)),
                        minlength=len(self.attractors) + 1)
        out = {a.name: int(k) for a, k in zip(self.attractors, n)}
        if n[-1]:
            out["undecided"] = int(n[-1])
        return out


# ---------------------------------------------------------------------------------------------------- sampling
def _tail_times(system: ODESystem, transient: float, horizon: float, samples: int, phases: int):
    """Output times [s] of a run's tail and each one's phase index (0 without forcing)."""
    T = system.forcing_period
    if T is None:
        return np.linspace(transient, horizon, samples), np.zeros(samples, dtype=np.int64)
    first = math.ceil(transient / T - 1e-12) * T
    k = np.arange(0, int(math.floor((horizon - first) / T * phases + 1e-9)) + 1)
    if len(k) < phases:
        raise ValueError(f"the tail from transient = {transient:g} s to horizon = {horizon:g} s holds no whole "
                         f"period of the forcing ({T:g} s): lengthen the horizon")
    return first + k * (T / phases), k % phases


@dataclass(frozen=True)
class _TailRuns:
    """One batch of runs to the horizon, sampled on the tail: each run's status and its samples' cell keys
    (picklable, for :func:`~solvers.ode.parallel.run_batches`).

    The templates run in every batch, as its first rows (rows do not interact, so every batch's
    templates end alike, and a few more rows cost a batched integrator next to nothing).  With
    ``early_stop`` the rows are watched before their tail too, on windows of the tail's length
    shifted back by whole ``shift`` [s] (whole forcing periods: the same phases): a template whose
    window's second half rests or repeats (an equilibrium, a periodic orbit) shows its cells (those of
    that half, joined over the windows; it stops at the first window that adds none); a run with :data:`ARRIVED` of the cells it visits over a window in such a
    template's has arrived there and stops, that window its tail.
    """

    system: ODESystem
    horizon: float
    times: np.ndarray
    phase: np.ndarray
    phases: int
    resolution: int
    rtol: float
    atol: float
    max_steps: int
    templates: np.ndarray
    early_stop: bool = True
    match: float = 0.5

    def tails(self, z: np.ndarray, horizon: float | None = None, times=None, t0=0.0, sampled=None):
        """The runs' statuses and tail samples ``(n, m, dim)`` (NaN after a run stopped, and for the rows that
        ``sampled`` leaves out), their end states; ``t0`` [s] per run or for all."""
        sol = integrate(self.system, z, t0, self.horizon if horizon is None else horizon, rtol=self.rtol,
                        atol=self.atol, max_steps=self.max_steps, t_eval=self.times if times is None else times,
                        t_eval_rows=sampled)
        return sol.status.numpy().astype(np.int8), sol.z_eval.numpy(), sol.z.numpy()

    @property
    def shift(self) -> float:
        """How far back each earlier window lies [s]: the tail's span, rounded up to whole forcing periods."""
        span = float(self.times[-1] - self.times[0])
        T = self.system.forcing_period
        if T is None:
            return span
        return max(1, math.ceil(span / T - 1e-9)) * T

    def __call__(self, z: np.ndarray):
        """``(status, keys)`` of the rows of ``z``, and ``(status, tails, keys)`` of the templates."""
        grid, k, m = Grid(self.system, self.resolution), len(self.templates), len(self.times)
        x = np.concatenate([self.templates, np.asarray(z, dtype=np.float64)])
        n, path = len(x), self.system.forcing_period is None
        status = np.full(n, int(Status.FINISHED), dtype=np.int8)
        keys = [None] * n
        tails = np.full((k, m, self.system.dim), np.nan)
        stop, t, done = {}, 0.0, np.zeros(n, dtype=bool)  # stop: a template's cells, by its row
        windows = int(self.times[0] // self.shift) if self.early_stop and self.shift > 0 else 0
        fin = int(Status.FINISHED)
        with torch.no_grad():
            for j in range(windows + 1, 0, -1):
                # every row runs on (a template to the end); the templates are sampled on this window, and
                # the runs once a template has shown cells they may arrive at
                live = np.nonzero(~done)[0]
                w = self.times - (j - 1) * self.shift
                sampled = (live < k) | bool(stop) | (j == 1)
                st, tail, end = self.tails(x[live], float(w[-1]), w, t, sampled)
                over = (st != fin) | (j == 1)
                got = {}  # the visited cells of the rows that stop here (none for an escape, a numerical end)
                if j > 1:
                    half = m // 2
                    for i in np.nonzero((live < k) & (st == fin))[0]:
                        if _kind(self.system, tail[i], self.phase, w, grid)[3]:
                            # its cells: those of the window's second half, on the attractor (the first
                            # half may still be arriving), joined to those of its later windows
                            # until a window adds none: then it has shown them all, and stops
                            c = cells_of(grid.visited(tail[i:i + 1, half:], self.phase[half:], path))
                            if live[i] in stop and np.isin(c, stop[live[i]]).all():
                                over[i] = True
                                got[i] = pad(stop[live[i]][None], len(stop[live[i]]))[0]
                            else:
                                stop[live[i]] = np.union1d(stop.get(live[i], c), c)
                    cand = np.nonzero((live >= k) & (st == fin) & sampled)[0]
                    if len(cand) and stop:
                        kc = grid.visited(tail[cand], self.phase, False)
                        arrived = (shares(kc, list(stop.values())) >= ARRIVED).any(1)
                        over[cand[arrived]] = True
                        got.update(zip(cand[arrived], kc[arrived]))
                rest = np.array([i for i in np.nonzero(over & (st == fin))[0] if i not in got], dtype=np.int64)
                for i in rest[rest < k]:  # the templates: their tails' paths, and their cells of earlier windows
                    got[i] = grid.visited(tail[i:i + 1], self.phase, path)[0]
                    stop[live[i]] = np.union1d(stop.get(live[i], cells_of(got[i])), cells_of(got[i]))
                    got[i] = pad(stop[live[i]][None], len(stop[live[i]]))[0]
                runs = rest[rest >= k]
                if len(runs):  # a run's samples, or its path where they reach no template (it may seed one)
                    kr = grid.visited(tail[runs], self.phase, False)
                    own = ((shares(kr, list(stop.values())) >= self.match).any(1) if stop
                           else np.zeros(len(runs), dtype=bool))
                    got.update(zip(runs, kr))
                    if path and (~own).any():
                        kr = grid.visited(tail[runs[~own]], self.phase, True)
                        got.update(zip(runs[~own], kr))
                rows = live[over]
                status[rows], done[rows] = st[over], True
                for i in np.nonzero(over)[0]:
                    keys[live[i]] = got.get(i, np.full(1, PAD, dtype=np.int64))
                tmpl = rows < k
                tails[rows[tmpl]] = tail[over][tmpl]
                x[live[~over]], t = end[~over], float(w[-1])
                if done.all():
                    break
        width = max(int((kr != PAD).sum()) for kr in keys)
        keys = np.stack([pad(kr[None], width)[0] for kr in keys])
        return status[k:], keys[k:], (status[:k], tails, keys[:k])


# ---------------------------------------------------------------------------------------------------- kinds
def _kind(system: ODESystem, tail: np.ndarray, phase: np.ndarray, times: np.ndarray, grid: Grid):
    """(kind, period [s], point, arrived) of the attractor whose samples ``tail`` ``(m, dim)`` are: an
    equilibrium or a forced orbit read off their last half, an autonomous orbit off its last returns to a
    section (the first samples may still be arriving).  ``arrived``: the tail rests or repeats (not
    where it still spirals into an equilibrium, whose returns contract to a point the flow rests at)."""
    half = len(tail) // 2
    whole, whole_times = tail, times
    tail, phase, times = tail[half:], phase[half:], times[half:]
    u = grid.units(tail.copy())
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
    u, times = grid.units(whole.copy()), whole_times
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
    up, x, pts = up[near][-MIN_RETURNS:], x[near][-MIN_RETURNS:], pts[near][-MIN_RETURNS:]
    if len(up) == MIN_RETURNS and np.abs(pts[1:] - pts[:-1]).max() <= PERIOD_TOL:
        # returns where the flow's speed falls towards 0 (geometrically: s_k = S + c q^k, S extrapolated
        # from three) spiral into an equilibrium, however close they come to each other
        speed = np.linalg.norm(f[up] + x[:, None] * (f[up + 1] - f[up]), axis=1)
        d1, d2 = speed[1] - speed[0], speed[2] - speed[1]
        if d1 < 0 and d2 < 0 and d2 > d1:
            q = d2 / d1
            if speed[2] + d2 * q / (1 - q) < SPIRAL * speed[0]:
                return "equilibrium", float("nan"), tail[-1], False
        t_cross = times[up] + x * (times[up + 1] - times[up])
        return "periodic orbit", float(np.mean(np.diff(t_cross))), tail[-1], True
    return "bounded aperiodic", float("nan"), tail[-1], False


def _attractor(name, system, tail, phase, times, grid, keys, found) -> Attractor:
    kind, period, point = _kind(system, tail, phase, times, grid)[:3]
    point = grid.lower + grid.units(np.asarray(point, dtype=np.float64)) * grid.width  # periodic ones wrapped
    return Attractor(name=name, kind=kind, period=period, point=point,
                     lower=tail.min(0), upper=tail.max(0), cells=cells_of(keys), found=found)


def _same_equilibrium(a: Attractor, attractors: list, grid: Grid) -> int:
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


def _unbounded(name: str, dim: int) -> Attractor:
    nan = np.full(dim, np.nan)
    return Attractor(name=name, kind="unbounded", period=float("nan"), point=nan, lower=nan, upper=nan,
                     cells=np.zeros(0, dtype=np.int64))


def attractor_labels(
    system: ODESystem,
    z,
    *,
    horizon: float,
    transient: float,
    known: Mapping[str, object] | None = None,
    samples: int = 400,
    phases: int = 8,
    resolution: int = 100,
    match: float = 0.5,
    rtol: float = 1e-8,
    atol: float = 1e-6,
    max_steps: int = 1_000_000,
    early_stop: bool = True,
    executor=None,
    batch_size: int = BATCH_ROWS,
    retries: int = DEFAULT_RETRIES,
) -> AttractorLabels:
    """Which attractor each point's run reaches, and the attractors, found or given.

    Parameters
    ----------
    system : ODESystem
        The dynamics; with a ``forcing_period`` the tails are sampled stroboscopically.  Its
        escape box decides ``unbounded``.  It needs no equilibrium (``equilibrium=None``).
    z : array_like, shape (n, dim)
        Initial points (anywhere: the box only sets the cells' scale).
    horizon : float
        Where each run ends [s].
    transient : float
        Where its tail begins [s], ``0 <= transient < horizon``.
    known : mapping of str to array_like, optional
        Templates: attractor name to an initial point whose run reaches that attractor, in the
        order the attractors are to be listed.  A template whose run escapes names the unbounded
        class.  Without templates every attractor is found.
    samples : int
        Tail samples of a run of an autonomous system (equally spaced, both ends included).
    phases : int
        Samples per forcing period of a forced system, at equally spaced phases.
    resolution : int
        Cells per box width and coordinate.
    match : float
        The share of a run's tail samples that must lie in an attractor's cells, in (0, 1].
    rtol, atol : float
        The integrator's tolerances (pybasin's and bSTAB's 1e-8 / 1e-6 by default).
    max_steps : int
        Steps per run before it stops undecided.
    early_stop : bool
        Stop a run before its tail where :data:`ARRIVED` of the cells it visits over an earlier window
        of the tail's length (at the same phases of the forcing) lie in the cells of one template's
        equilibrium or periodic orbit: it has arrived there (default).
        Off: every run goes to ``horizon`` (as pybasin and bSTAB run them).
    executor : optional
        Runs the batches (:mod:`sampling.executors`); None: here, in order.
    batch_size : int
        Runs per batch.
    retries : int
        Resubmissions of a failed batch.

    Returns
    -------
    AttractorLabels

    Raises
    ------
    ValueError
        Naming the bad argument: a horizon, transient, count or share out of range, a template
        of the wrong shape, two templates that reach one attractor, a tail that holds no whole
        forcing period.
    """
    if not isinstance(system, ODESystem):
        raise TypeError(f"system must be an ODESystem, got {type(system).__name__}")
    horizon = positive_number("horizon [s]", horizon)
    transient = float(transient)
    if not (0.0 <= transient < horizon):
        raise ValueError(f"transient must lie in [0, horizon = {horizon:g}) s, got {transient!r}")
    samples, phases = positive_int("samples", samples), positive_int("phases", phases)
    resolution = positive_int("resolution", resolution)
    if isinstance(match, bool) or not isinstance(match, (int, float)) or not 0.0 < match <= 1.0:
        raise ValueError(f"match must be a share in (0, 1], got {match!r}")
    check_executor(executor)
    zz = system.check_z(z).numpy()
    names, starts = [], []
    for name, p in (known or {}).items():
        names.append(str(name))
        starts.append(system.check_z(p, f"known[{name!r}]").numpy()[0])
    if len(set(names)) != len(names):
        raise ValueError(f"known: template names must differ, got {names}")
    times, phase = _tail_times(system, transient, horizon, samples, phases)
    runs = _TailRuns(system, horizon, times, phase, phases, resolution, positive_number("rtol", rtol),
                     positive_number("atol", atol), positive_int("max_steps", max_steps),
                     np.asarray(starts, dtype=np.float64).reshape(-1, system.dim), bool(early_stop), float(match))
    grid = Grid(system, resolution)

    n = len(zz)
    status = np.zeros(n, dtype=np.int8)
    batches, template_runs = {}, []

    def store(lo, hi, got):
        status[lo:hi], batches[lo] = got[0], got[1]
        template_runs.append(got[2])

    run_batches(runs, zz, executor, batch_size=batch_size, on_result=store, retries=retries)
    width = max(int((b != PAD).sum(1).max(initial=1)) for b in batches.values())
    keys = np.concatenate([pad(batches[lo], width) for lo in sorted(batches)])
    attractors, cells = _templates(runs, grid, names, template_runs[0], match)
    escaped = status == int(Status.ESCAPED)
    undecided = numerical(status)
    if escaped.any() and not any(a.kind == "unbounded" for a in attractors):
        attractors.append(_unbounded(UNBOUNDED, system.dim))
        cells.append(np.zeros(0, dtype=np.int64))
    label = np.full(n, -1, dtype=np.int64)
    share = np.zeros(n)
    unb = next((i for i, a in enumerate(attractors) if a.kind == "unbounded"), -1)
    label[escaped] = unb
    bounded = ~escaped & ~undecided
    rows = np.nonzero(bounded)[0]
    if len(rows) and cells:
        got, got_share = assign(keys, rows, cells, match)
        ok = got >= 0
        label[rows[ok]], share[rows[ok]] = got[ok], got_share[ok]
        attractors = [dataclasses.replace(a, cells=c) for a, c in zip(attractors, cells)]
        rows = rows[~ok]
    groups = discover(keys, rows, match)
    if groups:  # each found attractor's kind is read off its first run, all of them in one batch
        with torch.no_grad():
            tails = runs.tails(zz[[g[0] for g in groups]])[1]
        for (first, members, c), tail in zip(groups, tails):
            a = _attractor(f"attractor {sum(a.found for a in attractors) + 1}", system, tail, phase, times, grid,
                           c, True)
            same = _same_equilibrium(a, attractors, grid)
            if same < 0:
                attractors.append(a)
                same = len(attractors) - 1
            else:  # the rest point of one listed already, whose runs came to rest in a neighbouring cell
                attractors[same] = dataclasses.replace(attractors[same], cells=np.union1d(attractors[same].cells, c))
            label[members] = same
            share[members] = shares(keys[members], [attractors[same].cells])[:, 0]
    settings = {"system": system.fingerprint, "horizon": horizon, "transient": transient,
                "samples": len(times), "phases": phases if system.forcing_period is not None else None,
                "resolution": resolution, "match": float(match), "rtol": float(rtol), "atol": float(atol),
                "early_stop": bool(early_stop),
                "known": dict(zip(names, (s.tolist() for s in starts)))}
    return AttractorLabels(z=zz, attractor=label, attractors=tuple(attractors), status=status, share=share,
                           settings=settings)


def _templates(runs: _TailRuns, grid: Grid, names, got, match: float):
    """The templates' attractors and cells from their runs ``got = (status, tails, keys)``, each read off
    its tail (a bounded aperiodic set's cells then grow with the runs that reach it, :func:`~solvers.region.cells.assign`)."""
    out, cells = [], []
    for name, st, tail, k in zip(names, *got):
        if st == int(Status.ESCAPED):
            a = _unbounded(name, runs.system.dim)
        elif numerical(st):
            raise ValueError(f"known[{name!r}]: the template's run ended for a numerical reason "
                             f"({Status(int(st)).message})")
        else:
            # (a template that stopped early shows an earlier window: the same phases, and periods do
            # not depend on where the times start)
            a = _attractor(name, runs.system, tail, runs.phase, runs.times, grid, k, False)
        for b, c in zip(out, cells):
            same = (a.kind == b.kind == "unbounded") or (
                len(c) and len(a.cells) and shares(k[None], [c])[0, 0] >= match)
            if same:
                raise ValueError(f"known: the templates {b.name!r} and {name!r} reach the same attractor "
                                 f"({b.describe()})")
        out.append(a)
        cells.append(a.cells)
    return out, cells
