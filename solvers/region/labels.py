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

Where the integrator's tolerance can decide a label, the runs are audited
(:mod:`solvers.region.runs`, which holds what one batch of runs does), and a
:class:`ToleranceWarning` says how many labels changed at which tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import warnings

import numpy as np

from ..ode.checks import positive_int, positive_number
from .ellipsoid import Ellipsoid, lyapunov_ellipsoid
from ..ode.orbits import autonomous
from ..ode.parallel import DEFAULT_RETRIES, run_batches
from ..ode.status import NUMERICAL, Outcome, numerical
from ..ode.system import ODESystem
from .runs import AUDIT_LEVELS, AUDIT_RUNS, Along, LabelRuns, empty_results, region_event

__all__ = ["LabelResult", "Along", "along_times", "Labeller", "label", "label_details", "labeller", "region_event",
           "KINDS", "ROA_HORIZON", "DEFAULT_HORIZON", "LABEL_RTOL", "LABEL_ATOL", "label_horizon",
           "UndecidedLabelWarning", "ToleranceWarning", "AUDIT_RUNS", "AUDIT_LEVELS", "LabelRuns"]

KINDS = ("tlroa", "roa")
#: Default horizon of the ``roa`` label [s]: settles (enters A_ini) within 10 s.
ROA_HORIZON = 10.0
#: Default horizon of the ``tlroa`` label [s] (the seed case's T).
DEFAULT_HORIZON = 2.25
LABEL_RTOL = 1e-5
LABEL_ATOL = 1e-5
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
    outcome : ndarray of int8, shape (batch,), or None
        Why each run stopped, by cause: :class:`~solvers.ode.status.Outcome` codes (settled,
        not settled by the horizon, escaped, pole slip, unreachable, periodic orbit, step limit,
        ...); :meth:`outcome_counts` in words.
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
    outcome: "np.ndarray | None" = None

    def outcome_counts(self) -> dict[str, int]:
        """How many runs ended each way, ``{"settled": 812, "pole slip": 1140, ...}`` (outcomes that occur)."""
        if self.outcome is None:
            return {}
        codes, counts = np.unique(self.outcome, return_counts=True)
        return {Outcome(int(c)).text: int(k) for c, k in zip(codes, counts)}

    @property
    def decided(self) -> np.ndarray:
        """Whether each label is decided: False where the run ended for a numerical reason
        (:data:`~solvers.ode.status.NUMERICAL`; its label is False only as a placeholder)."""
        return ~numerical(self.status)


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
        Integrator settings (:func:`~solvers.ode.integrator.integrate`).  On the seed case 1e-5
        gives the labels of 1e-9 on 20,000 uniform points and 4,000 band points; points that hug
        the boundary (backward runs' samples near the horizon) flip a few per cent, 1e-7 none.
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
    zz = system.check_z(z)
    ell = ellipsoid if ellipsoid is not None else lyapunov_ellipsoid(system)
    work = LabelRuns(system, ell, T, method, float(rtol), float(atol), dt, int(chunk), _modulo(system, modulo_period),
                     along_times(system, along), _orbit_exit(system, orbit_exit),
                     positive_int("max_steps", max_steps), _audit_runs(audit))
    times = work.along
    n = zz.shape[0]
    labels, ttr, status, outcome = empty_results(n)
    passed = []
    audits = []
    if batch_size is None:
        batch_size = int(chunk) if executor is None else int(min(5000, max(250, -(-n // 4))))
    batch_size = max(1, min(int(batch_size), max(n, 1)))

    def take(lo, hi, got):
        labels[lo:hi], ttr[lo:hi], status[lo:hi], part, record, outcome[lo:hi] = got
        passed.append((lo, part))
        audits.append(record)
        if on_batch is not None:
            on_batch(lo, hi, LabelResult(*got[:3], kind, T, system.fingerprint, ell.level, part, record, got[5]))
        if progress is not None:
            progress(hi - lo)

    run_batches(work, zz.numpy(), executor, batch_size=batch_size, on_result=take, retries=retries,
                threads=worker_threads)
    res = Along.concat(sorted(passed, key=lambda p: p[0]), system.dim) if times else None
    out = LabelResult(labels, ttr, status, kind, T, system.fingerprint, ell.level, res, _merge_audits(audits, rtol),
                      outcome)
    _warn_undecided(out, system.name, rtol)
    return out


def _audit_runs(audit) -> int:
    """``audit`` as a number of runs >= 0 (0: no tolerance audit)."""
    if isinstance(audit, (bool, np.bool_)) or not isinstance(audit, (int, np.integer)) or audit < 0:
        raise ValueError(f"audit must be a number of runs >= 0 (0: no tolerance audit), got {audit!r}")
    return int(audit)


def _modulo(system: ODESystem, modulo_period) -> bool:
    """``modulo_period``, refused where the system declares no periodic coordinates."""
    if modulo_period and not getattr(system, "periodic", None):
        raise ValueError(f"modulo_period=True needs periodic coordinates, and system {system.name!r} declares none "
                         "(ODESystem(..., periodic={index: period}))")
    return bool(modulo_period)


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
        warnings.warn(f"{name}: {int(bad.sum())} of {len(bad)} labels are not decided, their runs ended for a "
                      f"numerical reason: {counts}; they are False only as a placeholder (LabelResult.decided)",
                      UndecidedLabelWarning, stacklevel=3)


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
