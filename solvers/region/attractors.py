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
  coordinate, the forcing's phase a further coordinate; a periodic coordinate wraps
  (:mod:`solvers.region.cells`).  An attractor is stored as a set of cells (the recurrence grid of
  Attractors.jl's mapping, kept as a sparse set): those of its template's *path*, the segments
  between samples cut into pieces shorter than a cell, and of the runs that reach it.
* A run reaches attractor A where at least ``match`` of the distinct cells its samples fall in
  are A's.  Known attractors come from *templates*: a name and an initial point whose run reaches
  it (a state on it, the equilibrium itself, or any state of its basin, as pybasin and bSTAB pose
  them).  A run that joins an attractor adds its cells to it, and the runs are matched again until
  none joins, so that a chaotic set's cells, which one tail covers only in part, fill in.  Runs
  that reach no known attractor are grouped alike: the first one's path cells seed a found
  attractor, grown by the same rule; then the next.
* A run that leaves the escape box is ``unbounded``; one that ends for a numerical reason (the step
  limit, a step below its floor, a non-finite state) is undecided (index -1).

An attractor's kind is read off one run's tail (its template's, or its first run's):
an *equilibrium* where the tail does not move (by :data:`PERIOD_TOL` box widths); a *periodic
orbit* where the stroboscopic points repeat after ``k`` forcing periods (period ``k T``), or where
an autonomous run's returns to a section through its last point agree (period: their mean
spacing); otherwise a *bounded aperiodic* set (chaotic or quasi-periodic).

Runs that have arrived at a template's equilibrium or periodic orbit stop before their tail
(``early_stop``; :class:`_TailRuns`).  docs/attractors.md tells the whole of it.

What it assumes: the tail has reached the attractor (``transient`` long enough), the attractors are
farther apart than a cell, and a template's path covers its attractor's cells.  A run still
converging at ``transient`` matches only with its samples that have arrived; one that matches no
attractor by ``match`` seeds a found attractor of its own, so ``AttractorLabels.attractors``
then lists more than the system holds.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from ..ode.checks import number, positive_int, positive_number
from ..ode.integrator import integrate
from ..ode.parallel import DEFAULT_RETRIES, check_executor, run_batches
from ..ode.status import Status, numerical
from ..ode.system import ODESystem
from ..ode.tableaux import embedded_pair
from ..ode.tables import Table
from .cells import PAD, Grid, assign, cells_of, discover, pad, shares
from .kinds import KINDS, PERIOD_TOL, Attractor, attractor_from, kind_of, same_equilibrium, unbounded_attractor

__all__ = ["Attractor", "AttractorLabels", "attractor_labels", "TemplateWarning", "KINDS", "UNBOUNDED", "PERIOD_TOL",
           "ARRIVED"]

#: The name of the class of runs that leave the escape box (unless a template that escapes names it).
UNBOUNDED = "unbounded"
#: A run has arrived at a template's equilibrium or periodic orbit (and stops early) where this share of
#: the cells it visits over a whole window lies in that template's cells (an autonomous orbit's path,
#: sampled at other points of it, may graze a neighbouring cell).
ARRIVED = 0.95
#: Rows per integration batch.
BATCH_ROWS = 4096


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
        The share of each run's cells in its attractor's (0 for ``unbounded`` and undecided runs).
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

    @property
    def coordinates(self) -> tuple[list[str], list[str]]:
        """The coordinates' names and units, the system's (``x1 ..`` and ``-`` where the settings lack them)."""
        names = self.settings.get("names") or [f"x{i + 1}" for i in range(self.z.shape[1])]
        return list(names), list(self.settings.get("units") or ["-"] * len(names))

    def table(self) -> Table:
        """One row per point: its coordinates (by the system's names), attractor, the run's status and
        its share in the attractor's cells; ``.to_csv(path)``, ``.to_pandas()``."""
        names, units = self.coordinates
        cols = {n: self.z[:, i] for i, n in enumerate(names)}
        cols.update({"attractor": self.names, "status": np.array([Status(int(c)).name.lower() for c in self.status],
                                                                  dtype=object), "share": self.share})
        return Table(cols, {n: u for n, u in zip(names, units) if u != "-"})

    def attractor_table(self) -> Table:
        """One row per attractor: name, kind, period [s], found, the runs that reach it, its point."""
        names = self.coordinates[0]
        counts = self.counts()
        cols = {"attractor": np.array([a.name for a in self.attractors], dtype=object),
                "kind": np.array([a.kind for a in self.attractors], dtype=object),
                "period": np.array([a.period for a in self.attractors], dtype=np.float64),
                "found": np.array([a.found for a in self.attractors], dtype=bool),
                "runs": np.array([counts.get(a.name, 0) for a in self.attractors], dtype=np.int64)}
        for i, n in enumerate(names):
            cols[f"point {n}"] = np.array([a.point[i] for a in self.attractors], dtype=np.float64)
        return Table(cols, {"period": "s"})

    def counts(self) -> dict[str, int]:
        """Runs per attractor name (and ``"undecided"``), in the order of :attr:`attractors`."""
        n = np.bincount(np.where(self.attractor >= 0, self.attractor, len(self.attractors)),
                        minlength=len(self.attractors) + 1)
        out = {a.name: int(k) for a, k in zip(self.attractors, n)}
        if n[-1]:
            out["undecided"] = int(n[-1])
        return out


class TemplateWarning(RuntimeWarning):
    """Two templates reach one attractor: the later one's entry has no runs of its own (``Attractor.same_as``)."""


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
    that half, joined over the windows; it stops at the first window that adds none); a run with
    :data:`ARRIVED` of the cells it visits over a window in such a template's has arrived there and
    stops, that window its tail.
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
    method: str = "dopri5"

    def tails(self, z: np.ndarray, horizon: float | None = None, times=None, t0=0.0, sampled=None):
        """The runs' statuses and tail samples ``(n, m, dim)`` (NaN after a run stopped, and for the rows that
        ``sampled`` leaves out), their end states; ``t0`` [s] per run or for all."""
        sol = integrate(self.system, z, t0, self.horizon if horizon is None else horizon, method=self.method,
                        rtol=self.rtol, atol=self.atol, max_steps=self.max_steps,
                        t_eval=self.times if times is None else times, t_eval_rows=sampled)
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
                        if kind_of(self.system, tail[i], self.phase, w, grid)[3]:
                            # its cells: those of the window's second half, on the attractor (the first
                            # half may still be arriving), joined to those of its later windows
                            # until a window adds none: then it has shown them all, and stops
                            c = cells_of(grid.visited(tail[i:i + 1, half:], self.phase[half:], path))
                            if live[i] in stop and np.isin(c, stop[live[i]]).all():
                                over[i] = True
                                got[i] = stop[live[i]]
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
                    got[i] = stop[live[i]]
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
    method: str = "dopri5",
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
        The share of the distinct cells a run's tail samples fall in that must be an attractor's, in
        (0, 1].
    rtol, atol : float
        The integrator's tolerances (pybasin's and bSTAB's 1e-8 / 1e-6 by default).
    method : {"dopri5", "tsit5", "dop853"}
        The integrator's embedded pair: DOPRI5 (pybasin's and bSTAB's), or DOP853, which at these
        tolerances takes 2.3-3.1 times fewer steps (docs/attractors.md).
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
        of the wrong shape, a tail that holds no whole forcing period; or a system whose integration
        state is not its coordinates, or that has stages (a plant: its own labels answer).

    Warns
    -----
    TemplateWarning
        Where two templates reach one attractor.
    """
    _check_system(system)
    horizon = positive_number("horizon [s]", horizon)
    transient = float(transient)
    if not (0.0 <= transient < horizon):
        raise ValueError(f"transient must lie in [0, horizon = {horizon:g}) s, got {transient!r}")
    samples, phases = positive_int("samples", samples), positive_int("phases", phases)
    resolution = positive_int("resolution", resolution)
    if not 0.0 < number("match", match) <= 1.0:
        raise ValueError(f"match must be a share in (0, 1], got {match!r}")
    check_executor(executor)
    embedded_pair(method)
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
                     np.asarray(starts, dtype=np.float64).reshape(-1, system.dim), bool(early_stop), float(match),
                     method)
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
    if escaped.any() and not any(a.kind == "unbounded" and a.same_as is None for a in attractors):
        # a template named for the unbounded class whose own run stays bounded (here) keeps the name
        taken = [i for i, a in enumerate(attractors) if a.name == UNBOUNDED]
        if taken and attractors[taken[0]].same_as is not None:
            attractors[taken[0]] = unbounded_attractor(UNBOUNDED, system.dim)
        else:
            attractors.append(unbounded_attractor(UNBOUNDED if not taken else f"{UNBOUNDED} (escaped)", system.dim))
            cells.append(np.zeros(0, dtype=np.int64))
    label = np.full(n, -1, dtype=np.int64)
    share = np.zeros(n)
    unb = next((i for i, a in enumerate(attractors) if a.kind == "unbounded" and a.same_as is None), -1)
    label[escaped] = unb
    bounded = ~escaped & ~undecided
    rows = np.nonzero(bounded)[0]
    if len(rows) and cells:
        got, got_share = assign(keys, rows, cells, match)
        ok = got >= 0
        label[rows[ok]], share[rows[ok]] = got[ok], got_share[ok]
        attractors = [dataclasses.replace(a, cells=c) for a, c in zip(attractors, cells)]
        rows = rows[~ok]
    _found(runs, zz, keys, rows, match, attractors, grid, label, share)
    settings = {"system": system.fingerprint, "names": list(system.names), "units": list(system.units),
                "horizon": horizon, "transient": transient,
                "samples": len(times), "phases": phases if system.forcing_period is not None else None,
                "resolution": resolution, "match": float(match), "rtol": float(rtol), "atol": float(atol),
                "method": method,
                "early_stop": bool(early_stop),
                "known": dict(zip(names, (s.tolist() for s in starts)))}
    return AttractorLabels(z=zz, attractor=label, attractors=tuple(attractors), status=status, share=share,
                           settings=settings)


def _check_system(system) -> None:
    """An ``ODESystem`` integrated in its own coordinates, else an error naming what answers instead."""
    if not isinstance(system, ODESystem):
        raise TypeError(f"system must be an ODESystem, got {type(system).__name__}")
    if type(system).to_state is not ODESystem.to_state or system.n_stages > 1:
        # a run is watched on windows that restart from its analysis coordinates, and its end state is
        # named by them: a plant's PLL frequency is a saturating map of its integrator's state (a
        # runaway converter rests at w = wmax while that state grows), which neither survives
        raise ValueError(f"attractor_labels integrates a system in its own coordinates; {system.name!r} maps "
                         "its integration state to them (or has stages): label a plant with "
                         "solvers.label_details, whose outcomes say how each run ends (LabelResult.outcome_counts: "
                         "settled, pole slip: at the operating point a turn away, unreachable within the horizon, ...)")


def _found(runs: _TailRuns, zz, keys, rows, match: float, attractors: list, grid: Grid, label, share) -> None:
    """The attractors among the runs ``rows`` that reach none listed: appended to ``attractors`` (or merged into
    a listed equilibrium they rest at), their runs' ``label`` and ``share`` set."""
    groups = discover(keys, rows, match)
    if not groups:
        return
    with torch.no_grad():  # each found attractor's kind is read off its first run, all of them in one batch
        tails = runs.tails(zz[[g[0] for g in groups]])[1]
    for (first, members, c), tail in zip(groups, tails):
        a = attractor_from(f"attractor {sum(a.found for a in attractors) + 1}", runs.system, tail, runs.phase,
                           runs.times, grid, c, True)
        same = same_equilibrium(a, attractors, grid)
        if same < 0:
            attractors.append(a)
            same = len(attractors) - 1
        else:  # the rest point of one listed already, whose runs came to rest in a neighbouring cell
            attractors[same] = dataclasses.replace(attractors[same], cells=np.union1d(attractors[same].cells, c))
        label[members] = same
        share[members] = shares(keys[members], [attractors[same].cells])[:, 0]


def _templates(runs: _TailRuns, grid: Grid, names, got, match: float):
    """The templates' attractors and cells from their runs ``got = (status, tails, keys)``, each read off
    its tail (a bounded aperiodic set's cells then grow with the runs that reach it, :func:`~solvers.region.cells.assign`)."""
    out, cells = [], []
    for name, st, tail, k in zip(names, *got):
        if st == int(Status.ESCAPED):
            a = unbounded_attractor(name, runs.system.dim)
        elif numerical(st):
            raise ValueError(f"known[{name!r}]: the template's run ended for a numerical reason "
                             f"({Status(int(st)).message})")
        else:
            # (a template that stopped early shows an earlier window: the same phases, and periods do
            # not depend on where the times start)
            a = attractor_from(name, runs.system, tail, runs.phase, runs.times, grid, k, False)
        for b, c in zip(out, cells):
            same = b.same_as is None and ((a.kind == b.kind == "unbounded") or (
                len(c) and len(a.cells) and shares(k[None], [c])[0, 0] >= match))
            if same:
                warnings.warn(f"known: the templates {b.name!r} and {name!r} reach the same attractor "
                              f"({b.describe()}); its runs are {b.name!r}'s", TemplateWarning, stacklevel=3)
                a = dataclasses.replace(a, cells=np.zeros(0, dtype=np.int64), same_as=b.name)
                break
        out.append(a)
        cells.append(a.cells)
    return out, cells
