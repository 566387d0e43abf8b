"""The forward runs behind labels: the initial region as an event, one batch's runs and their
outcomes, the tolerance audit, the states the runs pass.

:func:`solvers.region.labels.label_details` resolves its settings and hands batches of
:class:`LabelRuns` to an executor; this module is what one batch does.  The tolerance audit: a
run that reaches the horizon without entering, escaping or being stopped by an event was decided
by the horizon alone, and there the integrator's error can decide the label (a lightly damped
system whose numerical error cancels its damping).  A sample of those runs (:data:`AUDIT_RUNS`) is
run again at tolerances :data:`AUDIT_FACTOR` times tighter; where a label changes, all of them are,
and the audit goes on one level tighter (at most :data:`AUDIT_LEVELS`).  Labels that still change
at the tightest level get the status ``TOLERANCE`` (undecided).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch

from ..ode.events import Event
from ..ode.integrator import integrate
from ..ode.orbits import OrbitWatch
from ..ode.status import STATUS_OUTCOMES, Outcome, Status, numerical
from ..ode.system import ODESystem, period_shift, period_vector
from .ellipsoid import Ellipsoid, EllipsoidFamily, quadratic_rows

__all__ = ["LabelRuns", "Along", "region_event", "empty_results", "ORBIT_WINDOWS", "AUDIT_RUNS", "AUDIT_FACTOR",
           "AUDIT_LEVELS", "AUDIT_STEPS"]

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
        return Event("entered initial region", rows=(_inside_family_rows, (*ellipsoid.tensors(), last)),
                     outcome=Outcome.SETTLED)
    if not modulo_period:
        return Event("entered initial region", lambda t, z, stage: ellipsoid.contains(z) & (stage == last),
                     rows=(_inside_rows, (*ellipsoid.tensors(), last)), outcome=Outcome.SETTLED)
    per = period_vector(system)
    P, center, level = ellipsoid.tensors()

    def inside(t, z, stage):
        return _inside_rows_wrapped(t, list(z.T), stage, P, center, level, last, per)

    return Event("entered initial region (modulo the periods)", inside,
                 rows=(_inside_rows_wrapped, (P, center, level, last, per)), outcome=Outcome.SETTLED)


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
        dz.append(d - period_shift(d, per[i]))
    return (quadratic_rows(dz, P) <= level) & (stage == last)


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



@dataclass(frozen=True)
class LabelRuns:
    """One batch's forward runs: a picklable callable ``runs(z)``, so a worker process can run it.

    ``runs(z) -> (labels, time_to_region, status, along, audit, outcome)`` for the points ``z``
    (analysis coordinates): what :func:`~solvers.region.labels.label_details` hands to its
    executor, one batch at a time.  Its fields are that function's settings, resolved.
    """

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
        labels, ttr, status, outcome = empty_results(n)
        events = self._events()
        passed = []
        for s in range(0, n, self.chunk):
            got, sol = self._run(zz[s : s + self.chunk], events, 0, along=True)
            labels[s : s + self.chunk], ttr[s : s + self.chunk], status[s : s + self.chunk], \
                outcome[s : s + self.chunk] = got
            if self.along:
                passed.append((s, self._passed(sol, self._entry(sol))))
        audit, redone = self._audit(zz, events, labels, ttr, status, outcome)
        along = None
        if self.along:
            along = Along.concat(passed, self.system.dim)
            if redone.any():  # a run labelled again is no evidence for the states its first run passed
                along = along.take(~redone[along.origin])
        return labels, ttr, status, along, audit, outcome

    def _entry(self, sol) -> np.ndarray:
        """Each run's time of entering the initial region [s] (``inf`` where it did not)."""
        return np.where(((sol.status == int(Status.EVENT)) & (sol.event == 0)).numpy(), sol.t.numpy(), np.inf)

    @property
    def t_end(self) -> float:
        """Where the runs end [s]: past T by the latest along time (the label of z(t) asks for entry by t + T)."""
        return self.T + (max(self.along) if self.along else 0.0)

    def _events(self) -> tuple:
        """The runs' events without the orbit watch: entering the initial region first, then the system's
        own early exits (pole slips, unreachable angles), which prove strict labels; modulo the periods a
        slip is no failure, so they are left out."""
        own = () if self.modulo_period else self.system.label_events(self.ellipsoid, self.t_end)
        return (region_event(self.system, self.ellipsoid, self.modulo_period), *own)

    def _run(self, part: torch.Tensor, events: tuple, level: int, along: bool = False):
        """``(labels, time_to_region, status, outcome)`` of the runs from ``part`` with ``events`` (:meth:`_events`)
        at audit ``level`` (0: as asked; each level tighter by :data:`AUDIT_FACTOR`), and the solution."""
        t_end = self.t_end
        # the orbit watch keeps memory per sample of this run: a new one per call
        watch = (OrbitWatch(self.system, len(part), window=t_end / ORBIT_WINDOWS, t_end=t_end,
                            reach=_reach(self.system, self.ellipsoid)).event(),) if self.orbits else ()
        f = AUDIT_FACTOR ** level
        sol = integrate(self.system, part, 0.0, t_end, method=self.method, rtol=self.rtol / f, atol=self.atol / f,
                        dt=None if self.dt is None else self.dt / f ** 0.25,
                        max_steps=self.max_steps * AUDIT_STEPS ** level,
                        events=(*events, *watch), t_eval=(self.along or None) if along else None)
        entry = self._entry(sol)
        hit = entry <= self.T * (1 + 1e-12)
        status = sol.status.numpy().astype(np.int8)
        return (hit, np.where(hit, entry, np.inf), status, _outcomes(status, sol.event.numpy(), hit,
                                                                     (*events, *watch))), sol

    def _audit(self, zz: torch.Tensor, events: tuple, labels, ttr, status, outcome) -> tuple[dict, np.ndarray]:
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
            got, _ = self._run(zz[pick], events, level)
            record["audited"] += len(pick)
            changed = self._changed(got, labels[pick])
            if not changed.any():
                break
            if len(pick) < len(runs):  # the tolerance decides labels here: all of them again, tighter
                got, _ = self._run(zz[runs], events, level)
                pick, changed = runs, self._changed(got, labels[runs])
            record["changed"] += int(changed.sum())
            record["rtol"] = self.rtol / AUDIT_FACTOR ** level
            labels[pick], ttr[pick], status[pick], outcome[pick] = got
            redone[pick] = True
            if level == AUDIT_LEVELS:  # still changing at the tightest level: the tolerance decides them
                status[pick[changed]], outcome[pick[changed]] = int(Status.TOLERANCE), int(Outcome.TOLERANCE)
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
        ok = np.isfinite(ze).all(2) & ~numerical(sol.status.numpy())[:, None]
        rows, cols = np.nonzero(ok)
        own = entry[rows] - te[cols]
        y = own <= self.T * (1 + 1e-12)
        z = ze[rows, cols]
        if self.modulo_period:  # a wrapped label is the same on every copy: the one nearest the box's centre
            zt = torch.from_numpy(z)  # in place, through the one wrap rule
            zt -= period_shift(zt - torch.from_numpy(0.5 * (self.system.lower + self.system.upper)),
                               period_vector(self.system))
        return Along(z, y, rows.astype(np.int64), te[cols], np.where(y, own, np.inf))


def empty_results(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(labels, time_to_region, status, outcome)`` arrays for ``n`` runs, to be filled."""
    return np.zeros(n, bool), np.full(n, np.inf), np.zeros(n, np.int8), np.zeros(n, np.int8)


def _outcomes(status: np.ndarray, event: np.ndarray, hit: np.ndarray, events: Sequence[Event]) -> np.ndarray:
    """Each run's :class:`~solvers.ode.status.Outcome` code: its status's, or where an event stopped it,
    the one that event names (an entry after the horizon, which only ``along`` runs go on to see, is
    not settling)."""
    out = np.full(len(status), int(Outcome.OTHER_EVENT), np.int8)
    for st, oc in STATUS_OUTCOMES.items():
        out[status == int(st)] = int(oc)
    stopped = status == int(Status.EVENT)
    for k, e in enumerate(events):
        out[stopped & (event == k)] = int(e.outcome)
    out[stopped & (event == 0) & ~hit] = int(Outcome.NOT_SETTLED)
    return out


def _reach(system: ODESystem, ellipsoid: Ellipsoid) -> float:
    """How far the ellipsoid reaches from the equilibrium, in widths of the domain box (an upper bound:
    its centre's offset plus its largest semi-axis in those units)."""
    D = np.diag(system.upper - system.lower)
    S = np.linalg.inv(D @ ellipsoid.P @ D)  # the ellipsoid's shape in box widths
    offset = np.linalg.norm((ellipsoid.center - system.equilibrium) / np.diag(D))
    return float(offset + np.sqrt(ellipsoid.level * np.linalg.eigvalsh(0.5 * (S + S.T)).max()))
