"""Labels by forward simulation: does the flow from ``z`` enter the initial region in time?

``tlroa``: enters ``A_ini`` within the horizon T (the time-limited region of attraction).
``roa``: enters it within a long horizon (default 10 s), i.e. settles at ``z0``.  Both are strict
about pole slips: ``A_ini`` surrounds ``theta0`` itself, so a trajectory that settles at
``theta0 + 2 pi m`` never enters it.  Where inputs vary in time, entering counts only in the
last stage (``A_ini`` belongs to the final system).  A trajectory that diverges or leaves the
escape box is labelled False.  One that ends for a numerical reason (the step limit, a step
below the floor, a non-finite state: :data:`~solvers.ode.status.NUMERICAL`) decides no label:
``LabelResult.decided`` is False there, its label is False only as a placeholder, and a
:class:`UndecidedLabelWarning` counts them.

The tolerance audit: a run that reaches the horizon without entering, escaping or being stopped
by an event was decided by the horizon alone, and there the integrator's error can decide the
label (a lightly damped system whose numerical error cancels its damping).  A sample of those
runs is run again at tolerances 100 times tighter; where a label changes, all of them are, and
the audit goes on one level tighter (at most :data:`AUDIT_LEVELS`).  Labels that still change at
the tightest level get the status ``TOLERANCE`` (undecided), and a :class:`ToleranceWarning`
says how many changed at which tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import warnings

import numpy as np
import torch

from ..ode.checks import positive_int, positive_number
from .ellipsoid import Ellipsoid, EllipsoidFamily, lyapunov_ellipsoid, quadratic_rows
from ..ode.events import Event
from ..ode.integrator import integrate
from ..ode.orbits import OrbitWatch, autonomous
from ..ode.parallel import DEFAULT_RETRIES, run_batches
from ..ode.status import NUMERICAL, Status, numerical
from ..ode.system import ODESystem, period_vector

__all__ = ["LabelResult", "Along", "along_times", "Labeller", "label", "label_details", "labeller", "region_event",
           "KINDS", "ROA_HORIZON", "DEFAULT_HORIZON", "LABEL_RTOL", "LABEL_ATOL", "label_horizon",
           "UndecidedLabelWarning", "ToleranceWarning", "AUDIT_RUNS", "AUDIT_LEVELS"]

KINDS = ("tlroa", "roa")
#: Default horizon of the ``roa`` label [s]: settles (enters A_ini) within 10 s.
ROA_HORIZON = 10.0
#: Default horizon of the ``tlroa`` label [s] (the seed case's T).
DEFAULT_HORIZON = 2.25
LABEL_RTOL = 1e-5
LABEL_ATOL = 1e-5
#: A run's horizon over this is the first window in which the orbit watch waits for returns.
ORBIT_WINDOWS = 64
#: Runs that reached the horizon run again at tighter tolerances, per labelling batch (the audit).
AUDIT_RUNS = 32
#: Each audit level divides rtol and atol by this (dt of ``rk4`` by its fourth root, the same error).
AUDIT_FACTOR = 100.0
#: Audit levels at most: 1e-5 is checked against 1e-7, 1e-9 and 1e-11.
AUDIT_LEVELS = 3
#: Each audit level multiplies the step limit by this (the steps of a 5th-order pair grow as tol^(-1/5)).
AUDIT_STEPS = 3


class UndecidedLabelWarning(RuntimeWarning):
    """Some runs ended for a numerical reason and decide no label (``LabelResult.decided``)."""


class ToleranceWarning(RuntimeWarning):
    """The integrator's tolerance changed labels: the audited runs were labelled again, tighter."""


def label_horizon(kind: str, tlroa_horizon: float = DEFAULT_HORIZON, roa_horizon: float | None = None) -> float:
    """The horizon a label of ``kind`` answers [s]: ``tlroa_horizon`` (the TLRoA's T) for ``tlroa``,
    ``roa_horizon`` (default :data:`ROA_HORIZON`) for ``roa``: the one rule every caller uses."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if kind == "tlroa":
        return positive_number("horizon [s]", tlroa_horizon)
    return positive_number("roa_horizon [s]", ROA_HORIZON if roa_horizon is None else roa_horizon)


def region_event(system: ODESystem, ellipsoid: Ellipsoid, modulo_period: bool = False) -> Event:
    """Terminal event: inside ``ellipsoid`` while in the system's last stage.

    With ``modulo_period`` the system's periodic coordinates (:attr:`ODESystem.periodic`) are
    first moved by whole periods to the copy nearest the ellipsoid's centre, so that settling at
    the equilibrium plus a whole number of periods counts as entering it.
    """
    last = system.n_stages - 1
    if isinstance(ellipsoid, EllipsoidFamily):
        if modulo_period:
            raise ValueError("modulo_period is not available for a system family's labels")
        return Event("entered initial region", rows=(_inside_family_rows, (*ellipsoid.tensors(), last)))
    if not modulo_period:
        return Event("entered initial region", lambda t, z, stage: ellipsoid.contains(z) & (stage == last),
                     rows=(_inside_rows, (*ellipsoid.tensors(), last)))
    per = period_vector(system)
    P, center, level = ellipsoid.tensors()

    def inside(t, z, stage):
        return _inside_rows_wrapped(t, list(z.T), stage, P, center, level, last, per)

    return Event("entered initial region (modulo the periods)", inside,
                 rows=(_inside_rows_wrapped, (P, center, level, last, per)))


def _inside_rows(t, z, stage, P, center, level, last):
    """:func:`region_event`'s condition on rows."""
    return (quadratic_rows([zi - center[i] for i, zi in enumerate(z)], P) <= level) & (stage == last)


def _inside_family_rows(t, z, stage, P_all, center_all, level_all, last):
    """:func:`region_event`'s condition on the rows of a family's points: each row in its own member's ellipsoid."""
    zr, P, center, level = EllipsoidFamily.rows(z, P_all, center_all, level_all)
    return _inside_rows(t, zr, stage, P, center, level, last)


def _inside_rows_wrapped(t, z, stage, P, center, level, last, per):
    """:func:`region_event`'s condition on rows, periodic coordinates taken to the copy nearest the centre."""
    dz = []
    for i, zi in enumerate(z):
        d = zi - center[i]
        safe = torch.where(per[i] > 0, per[i], torch.ones_like(per[i]))
        dz.append(torch.where(per[i] > 0, d - safe * torch.round(d / safe), d))
    return (quadratic_rows(dz, P) <= level) & (stage == last)


@dataclass(frozen=True)
class LabelResult:
    """Labels with what produced them.

    Attributes
    ----------
    labels : ndarray of bool, shape (batch,)
    time_to_region : ndarray, shape (batch,)
        Time at which the trajectory entered the initial region [s] (``inf`` if it did not).
    status : ndarray of int8, shape (batch,)
        :class:`~solvers.ode.status.Status` codes.
    kind : str
    horizon : float
        Horizon of the forward runs [s].
    fingerprint : str
        The system's fingerprint.
    level : float
        Level of the initial region used.
    along : Along or None
        The states the runs passed at the ``along`` times, with their own exact labels (only when
        :func:`label_details` was asked for them).
    audit : dict or None
        The tolerance audit (:func:`label_details`): ``runs`` that reached the horizon, ``audited``
        (run again), ``changed`` (labels the tighter runs changed), ``rtol`` (the tightest relative
        tolerance the labels come from).
    """

    labels: np.ndarray
    time_to_region: np.ndarray
    status: np.ndarray
    kind: str
    horizon: float
    fingerprint: str
    level: float
    along: "Along | None" = None
    audit: "dict | None" = None

    @property
    def decided(self) -> np.ndarray:
        """Whether each label is decided: False where the run ended for a numerical reason
        (:data:`~solvers.ode.status.NUMERICAL`; its label is False only as a placeholder)."""
        return ~numerical(self.status)


@dataclass(frozen=True)
class Along:
    """States passed by labelled runs, each with its own label: labels at no extra simulation.

    A run from ``z`` that enters the initial region at ``t_e`` (or never) says of the state
    ``z(t)`` it passes at time ``t`` that its own run enters at ``t_e - t``: ``z(t)`` is stable
    for the horizon T when ``t_e - t <= T``.  The runs go on to ``T + max(times)`` so that this
    holds for every ``t`` asked for; the pole-slip and unreachable early exits stay exact.  As
    for any label, an entry is seen at the end of the step that made it, so a state whose own
    entry falls within a step of T may get the other label from a run of its own (1 in 2,000 of
    the states passed in the first 0.3 s at d = 8, none of those in the first 0.15 s:
    ``benchmarks/along_labels.py``).

    Attributes
    ----------
    z : ndarray, shape (m, dim)
        The states passed (analysis coordinates), those of runs still going at their time.
    labels : ndarray of bool, shape (m,)
    origin : ndarray of int, shape (m,)
        Row of the labelled point whose run passed each state.
    t : ndarray, shape (m,)
        Time after that point at which it was passed [s].
    time_to_region : ndarray, shape (m,)
        Each state's own time to the initial region [s] (``inf`` where its label is False).
    """

    z: np.ndarray
    labels: np.ndarray
    origin: np.ndarray
    t: np.ndarray
    time_to_region: np.ndarray

    def take(self, rows: np.ndarray) -> "Along":
        """The states at ``rows`` (an index or a boolean mask)."""
        return Along(self.z[rows], self.labels[rows], self.origin[rows], self.t[rows], self.time_to_region[rows])

    @staticmethod
    def concat(parts: "list[tuple[int, Along]]", dim: int) -> "Along":
        """One :class:`Along` of the parts ``(row offset, part)`` of a labelling call's batches."""
        parts = [(lo, a) for lo, a in parts if a is not None]
        if not parts:
            return Along(np.zeros((0, dim)), np.zeros(0, bool), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))

        def cat(f):
            return np.concatenate([a.origin + lo if f == "origin" else getattr(a, f) for lo, a in parts])

        return Along(*(cat(f) for f in ("z", "labels", "origin", "t", "time_to_region")))


def _resolve(system, kind, horizon, roa_horizon):
    """The label horizon [s]: ``horizon`` for either kind when given; a user's horizon is never ignored.

    ``tlroa``: ``horizon`` (default 2.25 s); a ``roa_horizon`` is refused.  ``roa``: ``horizon``
    or its older name ``roa_horizon`` (default :data:`ROA_HORIZON`); both at once must agree.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if kind == "tlroa":
        if roa_horizon is not None:
            raise ValueError(f"roa_horizon ({roa_horizon!r}) is the horizon of kind 'roa'; kind 'tlroa' labels "
                             "within horizon: pass horizon=...")
        T = positive_number("horizon [s]", DEFAULT_HORIZON if horizon is None else horizon)
    else:
        if horizon is not None and roa_horizon is not None and float(horizon) != float(roa_horizon):
            raise ValueError(f"horizon ({horizon!r}) and roa_horizon ({roa_horizon!r}) disagree: for kind 'roa' "
                             "they name the same horizon; give one")
        given = horizon if horizon is not None else roa_horizon
        T = positive_number("horizon [s]" if horizon is not None else "roa_horizon [s]",
                            ROA_HORIZON if given is None else given)
    switches = tuple(getattr(system, "switch_times", ()))
    if switches and switches[-1] >= T:
        raise ValueError(
            f"{system.name}: its inputs become constant only {switches[-1]:.6g} s after t = 0 (the start of its last "
            f"stage, e.g. the end of a fault's id ramp), not before the {kind} horizon of {T:g} s: A_ini counts only "
            "in the last stage, so every label would be False; shorten the ramp (fault.ramp_rate [A/s]) or lengthen "
            "the horizon"
        )
    return T


@dataclass(frozen=True)
class _LabelWork:
    """One batch's forward runs: picklable, so a worker process can run it."""

    system: ODESystem
    ellipsoid: Ellipsoid
    T: float
    method: str
    rtol: float
    atol: float
    dt: float | None
    chunk: int
    modulo_period: bool = False
    along: tuple[float, ...] = ()
    orbits: bool = False
    max_steps: int = 100_000
    audit: int = AUDIT_RUNS

    def __call__(self, zz) -> tuple:
        zz = torch.as_tensor(zz, dtype=torch.float64)
        n = zz.shape[0]
        labels = np.zeros(n, dtype=bool)
        ttr = np.full(n, np.inf)
        status = np.zeros(n, dtype=np.int8)
        passed = []
        for s in range(0, n, self.chunk):
            got, sol = self._run(zz[s : s + self.chunk], 0, along=True)
            labels[s : s + self.chunk], ttr[s : s + self.chunk], status[s : s + self.chunk] = got
            if self.along:
                passed.append((s, self._passed(sol, self._entry(sol))))
        audit, redone = self._audit(zz, labels, ttr, status)
        along = None
        if self.along:
            along = Along.concat(passed, self.system.dim)
            if redone.any():  # a run labelled again is no evidence for the states its first run passed
                along = along.take(~redone[along.origin])
        return labels, ttr, status, along, audit

    def _entry(self, sol) -> np.ndarray:
        """Each run's time of entering the initial region [s] (``inf`` where it did not)."""
        return np.where(((sol.status == int(Status.EVENT)) & (sol.event == 0)).numpy(), sol.t.numpy(), np.inf)

    def _run(self, part: torch.Tensor, level: int, along: bool = False):
        """``(labels, time_to_region, status)`` of the runs from ``part`` at audit ``level`` (0: as
        asked; each level tighter by :data:`AUDIT_FACTOR`), and the solution."""
        # the runs go on past T by the latest along time: the label of z(t) asks for entry by t + T
        t_end = self.T + (max(self.along) if self.along else 0.0)
        # the system's own early exits (pole slips, unreachable angles) prove strict labels; modulo the
        # periods a slip is no failure, so they are left out
        own = () if self.modulo_period else self.system.label_events(self.ellipsoid, t_end)
        events = (region_event(self.system, self.ellipsoid, self.modulo_period), *own)
        # the orbit watch keeps memory per sample of this run: a new one per call
        watch = (OrbitWatch(self.system, len(part), window=t_end / ORBIT_WINDOWS, t_end=t_end,
                            reach=_reach(self.system, self.ellipsoid)).event(),) if self.orbits else ()
        f = AUDIT_FACTOR ** level
        sol = integrate(self.system, part, 0.0, t_end, method=self.method, rtol=self.rtol / f, atol=self.atol / f,
                        dt=None if self.dt is None else self.dt / f ** 0.25, max_steps=self.max_steps * AUDIT_STEPS ** level,
                        events=(*events, *watch), t_eval=(self.along or None) if along else None)
        entry = self._entry(sol)
        hit = entry <= self.T * (1 + 1e-12)
        return (hit, np.where(hit, entry, np.inf), sol.status.numpy().astype(np.int8)), sol

    def _audit(self, zz: torch.Tensor, labels, ttr, status) -> tuple[dict, np.ndarray]:
        """The tolerance audit of the runs that reached the horizon (in place); its record and the
        rows labelled again."""
        runs = np.nonzero(status == int(Status.FINISHED))[0]
        record = {"runs": int(len(runs)), "audited": 0, "changed": 0, "rtol": self.rtol}
        redone = np.zeros(len(labels), bool)
        if not self.audit or not len(runs):
            return record, redone
        for level in range(1, AUDIT_LEVELS + 1):
            pick = runs if len(runs) <= self.audit else runs[np.unique(np.linspace(0, len(runs) - 1, self.audit).round()
                                                                          .astype(int))]
            got, _ = self._run(zz[pick], level)
            record["audited"] += len(pick)
            changed = self._changed(got, labels[pick])
            if not changed.any():
                break
            if len(pick) < len(runs):  # the tolerance decides labels here: all of them again, tighter
                got, _ = self._run(zz[runs], level)
                pick, changed = runs, self._changed(got, labels[runs])
            record["changed"] += int(changed.sum())
            record["rtol"] = self.rtol / AUDIT_FACTOR ** level
            labels[pick], ttr[pick], status[pick] = got
            redone[pick] = True
            if level == AUDIT_LEVELS:  # still changing at the tightest level: the tolerance decides them
                status[pick[changed]] = int(Status.TOLERANCE)
                labels[pick[changed]], ttr[pick[changed]] = False, np.inf
            runs = pick  # the next level audits these labels in turn
        return record, redone

    @staticmethod
    def _changed(got, labels) -> np.ndarray:
        """Where a tighter run does not confirm ``labels``: another label, or a numerical end."""
        return (got[0] != labels) | numerical(got[2])

    def _passed(self, sol, entry: np.ndarray) -> Along:
        """The states of ``sol`` at the along times, labelled by their own entry times."""
        te = np.asarray(self.along)
        ze = sol.z_eval.numpy()                                    # (batch, m, dim), NaN once a run stopped
        # runs that failed numerically are no evidence for the states they passed
        sound = np.isin(sol.status.numpy(), (int(Status.EVENT), int(Status.FINISHED), int(Status.ESCAPED)))
        ok = np.isfinite(ze).all(2) & sound[:, None]
        rows, cols = np.nonzero(ok)
        own = entry[rows] - te[cols]
        y = own <= self.T * (1 + 1e-12)
        z = ze[rows, cols]
        if self.modulo_period:  # a wrapped label is the same on every copy: the one nearest the box's centre
            centre = 0.5 * (self.system.lower + self.system.upper)
            for k, p in self.system.periodic.items():
                z[:, k] -= p * np.round((z[:, k] - centre[k]) / p)
        return Along(z, y, rows.astype(np.int64), te[cols], np.where(y, own, np.inf))


def label_details(
    system: ODESystem,
    z,
    horizon: float | None = None,
    kind: str = "tlroa",
    *,
    ellipsoid: Ellipsoid | None = None,
    roa_horizon: float | None = None,
    method: str = "dopri5",
    rtol: float = LABEL_RTOL,
    atol: float = LABEL_ATOL,
    dt: float | None = None,
    chunk: int = 200_000,
    executor=None,
    batch_size: int | None = None,
    progress: Callable[[int], object] | None = None,
    on_batch: Callable[[int, int, "LabelResult"], object] | None = None,
    retries: int = DEFAULT_RETRIES,
    worker_threads: int | None = 1,
    modulo_period: bool = False,
    along: Sequence[float] | None = None,
    orbit_exit: bool | None = None,
    max_steps: int = 100_000,
    audit: int = AUDIT_RUNS,
) -> LabelResult:
    """Stability labels from forward runs with early exit, with times-to-region and statuses.

    Parameters
    ----------
    system : ODESystem
    z : array_like or torch.Tensor, shape (batch, dim) or (dim,)
        Points in analysis coordinates.
    horizon : float, optional
        The label's horizon [s], for either kind: ``tlroa`` enters the initial region within it
        (default 2.25 s, the TLRoA horizon T), ``roa`` settles within it (default
        :data:`ROA_HORIZON`, 10 s).
    kind : {"tlroa", "roa"}
    ellipsoid : Ellipsoid, optional
        The initial region (default :func:`~solvers.region.ellipsoid.lyapunov_ellipsoid` at level 1e-3).
    roa_horizon : float, optional
        The older name of ``horizon`` for ``kind="roa"`` [s] (both at once must agree; refused with
        ``kind="tlroa"``).
    method, rtol, atol, dt
        Integrator settings (:func:`~solvers.ode.integrator.integrate`).  On the seed case the
        defaults (1e-5) give the same labels as 1e-9 on 20,000 uniform points and on 4,000
        points of a band around the boundary; points that hug the boundary itself (samples
        of backward runs near the horizon) need tighter tolerances: there 1e-5 flips a few
        per cent of them, 1e-7 none.
    chunk : int
        Points integrated at once (bounds memory), at least 1.
    executor : object, optional
        Where the batches run: ``None`` (here, default), a :class:`concurrent.futures.Executor`,
        a Dask ``distributed.Client`` or anything with ``submit(fn, *args)`` returning a future
        (:func:`solvers.ode.parallel.run_batches`; :func:`sampling.executors.open_executor` builds
        them).  Every point is integrated on its own (per-sample steps), so the labels do not
        depend on the executor or the batching.
    batch_size : int, optional
        Points per task (default: ``chunk`` in-process, else about four tasks per 1,000 points,
        at most 5,000 and at least 250 points per task).
    progress : callable, optional
        ``progress(n)`` after each finished batch of ``n`` labels (a progress bar's ``update``).
    on_batch : callable, optional
        ``on_batch(lo, hi, result)`` with the :class:`LabelResult` of rows ``lo:hi`` as each
        batch finishes (in finishing order): where a store appends them.
    retries : int
        Resubmissions of a failed or lost task before its error is raised.
    worker_threads : int or None
        torch threads in each worker of an ``executor`` (default 1; ``None``: leave them).
    modulo_period : bool
        Count settling at the equilibrium plus whole periods of the system's periodic coordinates
        (:attr:`ODESystem.periodic`) as entering A_ini (default False: strict, a pole slip is a
        loss of synchronism, as the plant's labels are).  The system's own early exits are then
        not used; strict labels use them (for a general system with periodic coordinates: a run
        that settles at a copy of the equilibrium a whole period away stops there, not settled).
    along : sequence of float, optional
        Times after the start [s], each > 0 (none: as None): also return the states each run passes at these
        times, with their own exact labels (:class:`Along`, ``result.along``), at the cost of
        running every run up to ``horizon + max(along)`` instead of ``horizon``.  For systems
        with one stage, whose flow does not depend on the time (what reverse-time runs assume
        too).  With ``modulo_period`` the states' periodic coordinates are moved by whole periods
        to the copy nearest the box's centre (the same wrapped label).
    orbit_exit : bool, optional
        Stop a run that has converged onto a periodic orbit (a rotation, a limit cycle) as not
        settling, rather than run it to the horizon (:class:`~solvers.ode.orbits.OrbitWatch`:
        its returns to a section of its own agree to 1e-3 of the box).  Default
        :attr:`ODESystem.watch_orbits` (False: the watch can stop a run that shadows a saddle
        orbit and would still settle; a plant proves its pole slips by its own events).  Only
        where ``f`` does not depend on time (True is refused there), and only where the orbits
        the runs meet attract: it then gives the watch-off labels many times faster.
    max_steps : int
        Attempted steps per run before it stops with ``MAX_STEPS`` (undecided, not unstable).
    audit : int
        Runs per batch that reached the horizon to run again at tighter tolerances (the tolerance
        audit, module docstring; 0: none).  A run that reaches the horizon without entering,
        escaping or being stopped by an event is what the audit checks; a plant's runs all end
        by an event (they settle, slip a pole or cannot reach the equilibrium's angle), so there
        it costs nothing.

    Warns
    -----
    UndecidedLabelWarning
        Where runs ended for a numerical reason (their count by status): their labels are not
        decided (``result.decided``), not unstable.
    ToleranceWarning
        Where the audit changed labels: how many, and the tolerance they come from now.

    Raises
    ------
    ValueError
        Naming the argument: an unknown ``kind``, a horizon that is not a positive finite
        number (None included), a ``chunk``, ``max_steps`` or ``audit`` that is not a positive
        integer (``audit`` may be 0), bad points.

    Returns
    -------
    LabelResult
    """
    T = _resolve(system, kind, horizon, roa_horizon)
    chunk = positive_int("chunk", chunk)
    max_steps = positive_int("max_steps", max_steps)
    if isinstance(audit, (bool, np.bool_)) or not isinstance(audit, (int, np.integer)) or audit < 0:
        raise ValueError(f"audit must be a number of runs >= 0 (0: no tolerance audit), got {audit!r}")
    zz = system.check_z(z)
    ell = ellipsoid if ellipsoid is not None else lyapunov_ellipsoid(system)
    if modulo_period and not getattr(system, "periodic", None):
        raise ValueError(f"modulo_period=True needs periodic coordinates, and system {system.name!r} declares none "
                         "(ODESystem(..., periodic={index: period}))")
    times = along_times(system, along)
    work = _LabelWork(system, ell, T, method, float(rtol), float(atol), dt, int(chunk), bool(modulo_period), times,
                      _orbit_exit(system, orbit_exit), max_steps, int(audit))
    n = zz.shape[0]
    labels = np.zeros(n, dtype=bool)
    ttr = np.full(n, np.inf)
    status = np.zeros(n, dtype=np.int8)
    passed = []
    audits = []
    if batch_size is None:
        batch_size = int(chunk) if executor is None else int(min(5000, max(250, -(-n // 4))))
    batch_size = max(1, min(int(batch_size), max(n, 1)))

    def take(lo, hi, got):
        labels[lo:hi], ttr[lo:hi], status[lo:hi], part, record = got
        passed.append((lo, part))
        audits.append(record)
        if on_batch is not None:
            on_batch(lo, hi, LabelResult(*got[:3], kind, T, system.fingerprint, ell.level, part, record))
        if progress is not None:
            progress(hi - lo)

    run_batches(work, zz.numpy(), executor, batch_size=batch_size, on_result=take, retries=retries,
                threads=worker_threads)
    res = Along.concat(sorted(passed, key=lambda p: p[0]), system.dim) if times else None
    out = LabelResult(labels, ttr, status, kind, T, system.fingerprint, ell.level, res, _merge_audits(audits, rtol))
    _warn_undecided(out, system.name, rtol)
    return out


def _merge_audits(records: list[dict], rtol: float) -> dict:
    """One audit record of a call's batches (the tightest tolerance any label comes from)."""
    out = {"runs": 0, "audited": 0, "changed": 0, "rtol": float(rtol)}
    for r in records:
        for k in ("runs", "audited", "changed"):
            out[k] += r[k]
        out["rtol"] = min(out["rtol"], r["rtol"])
    return out


def _warn_undecided(result: LabelResult, name: str, rtol: float) -> None:
    """The warnings of a labelling call: labels the tolerance changed, labels not decided."""
    a = result.audit
    if a["changed"]:
        warnings.warn(f"{name}: the integrator's tolerance decides labels here: {a['changed']} of the {a['runs']} runs "
                      f"that reached the horizon changed label when run again tighter (audited {a['audited']}); they "
                      f"are labelled at rtol = {a['rtol']:.0e} (from {rtol:.0e}): pass a tighter rtol and atol",
                      ToleranceWarning, stacklevel=3)
    bad = ~result.decided
    if bad.any():
        counts = ", ".join(f"{int((result.status == int(c)).sum())} {c.name} ({c.message})" for c in sorted(NUMERICAL)
                           if (result.status == int(c)).any())
        warnings.warn(f"{name}: {int(bad.sum())} of {len(bad)} labels are not decided, their runs ended for a numerical "
                      f"reason: {counts}; they are False only as a placeholder (LabelResult.decided)",
                      UndecidedLabelWarning, stacklevel=3)


def _reach(system: ODESystem, ellipsoid: Ellipsoid) -> float:
    """How far the ellipsoid reaches from the equilibrium, in widths of the domain box (an upper bound:
    its centre's offset plus its largest semi-axis in those units)."""
    D = np.diag(system.upper - system.lower)
    S = np.linalg.inv(D @ ellipsoid.P @ D)  # the ellipsoid's shape in box widths
    offset = np.linalg.norm((ellipsoid.center - system.equilibrium) / np.diag(D))
    return float(offset + np.sqrt(ellipsoid.level * np.linalg.eigvalsh(0.5 * (S + S.T)).max()))


def _orbit_exit(system: ODESystem, orbit_exit: bool | None) -> bool:
    """Whether runs stop on periodic orbits: the system's default (:attr:`ODESystem.watch_orbits`) where
    ``orbit_exit`` is None, and only for dynamics that do not depend on time."""
    if orbit_exit is not None and not isinstance(orbit_exit, (bool, np.bool_)):
        raise ValueError(f"orbit_exit must be True, False or None (the system's default), got {orbit_exit!r}")
    want = bool(getattr(system, "watch_orbits", False)) if orbit_exit is None else bool(orbit_exit)
    if not want:
        return False
    if autonomous(system):
        return True
    if orbit_exit:
        raise ValueError(f"orbit_exit=True needs dynamics that do not depend on time, and f of system {system.name!r} "
                         "does: a return to the same state need not repeat")
    return False


def along_times(system: ODESystem, along) -> tuple[float, ...]:
    """``along`` as a sorted tuple of distinct positive finite times [s] (empty for None or none given)."""
    if along is None:
        return ()
    if isinstance(along, (str, bytes)) or not hasattr(along, "__iter__"):
        raise ValueError(f"along must be a sequence of times [s], got {along!r}")
    ts = [positive_number("along times [s]", v) for v in along]
    if ts and int(system.n_stages) != 1:
        raise ValueError(f"{system.name}: along needs a system with one stage (its inputs constant in time): a state "
                         "passed in a later stage is not a start of the same system")
    return tuple(sorted(set(ts)))


def label(system: ODESystem, z, *args, **options) -> np.ndarray:
    """Stability labels, ``label_details(system, z, ...).labels``: a bool array ``(batch,)``.

    Takes exactly the arguments of :func:`label_details` (positional ``horizon``, ``kind``, and
    the keyword options ``ellipsoid``, ``roa_horizon``, ``method``, ``rtol``, ``atol``, ``dt``,
    ``chunk``, ``executor``, ``batch_size``, ``progress``, ``on_batch``, ``retries``,
    ``worker_threads``), documented there.
    """
    return label_details(system, z, *args, **options).labels


@dataclass(frozen=True)
class Labeller:
    """A labelling callable ``labeller(z) -> bool array`` of one system, kind and horizon.

    What :func:`surrogate.find_islands` and :func:`sampling.bisect_boundary` take as
    ``label_fn``; its attributes say what a check used (``kind``, ``horizon`` [s],
    ``fingerprint``, ``dim``).  Make one with :func:`labeller`.
    """

    system: ODESystem
    kind: str
    horizon: float | None
    options: dict

    @property
    def fingerprint(self) -> str:
        return self.system.fingerprint

    @property
    def dim(self) -> int:
        return self.system.dim

    def __call__(self, z) -> np.ndarray:
        opts = dict(self.options)
        if self.horizon is not None:
            opts["horizon"] = self.horizon
        return np.asarray(label(self.system, z, kind=self.kind, **opts), dtype=bool)


def labeller(system: ODESystem, kind: str = "tlroa", horizon: float | None = None, **label_options) -> Labeller:
    """The labels of ``system`` as a callable ``z -> bool array`` (a :class:`Labeller`).

    Parameters
    ----------
    system : ODESystem
    kind : {"tlroa", "roa"}
        The label (:func:`label_details`).
    horizon : float, optional
        For ``"tlroa"`` the horizon T [s], for ``"roa"`` the ``roa_horizon`` [s]; default
        :func:`label_details`'s.
    **label_options
        Further keyword options of :func:`label_details` (``ellipsoid``, ``rtol``, ...).
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return Labeller(system, kind, None if horizon is None else float(horizon), dict(label_options))
