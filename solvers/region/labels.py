"""Labels by forward simulation: does the flow from ``z`` enter the initial region in time?

``tlroa``: enters ``A_ini`` within the horizon T (the time-limited region of attraction).
``roa``: enters it within a long horizon (default 10 s), i.e. settles at ``z0``.  Both are strict
about pole slips: ``A_ini`` surrounds ``theta0`` itself, so a trajectory that settles at
``theta0 + 2 pi m`` never enters it.  Where inputs vary in time, entering counts only in the
last stage (``A_ini`` belongs to the final system).  A trajectory that diverges, leaves the
escape box or fails numerically is labelled False and counted in the status.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from ..ode.checks import positive_int, positive_number
from .ellipsoid import Ellipsoid, lyapunov_ellipsoid, quadratic_rows
from ..ode.events import Event
from ..ode.integrator import integrate
from ..ode.parallel import DEFAULT_RETRIES, run_batches
from ..ode.status import Status
from ..ode.system import ODESystem

__all__ = ["LabelResult", "Labeller", "label", "label_details", "labeller", "region_event", "KINDS", "ROA_HORIZON",
           "LABEL_RTOL", "LABEL_ATOL"]

KINDS = ("tlroa", "roa")
#: Default horizon of the ``roa`` label [s]: settles (enters A_ini) within 10 s.
ROA_HORIZON = 10.0
#: Default horizon of the ``tlroa`` label [s] (the seed case's T).
DEFAULT_HORIZON = 2.25
LABEL_RTOL = 1e-5
LABEL_ATOL = 1e-5


def region_event(system: ODESystem, ellipsoid: Ellipsoid, modulo_period: bool = False) -> Event:
    """Terminal event: inside ``ellipsoid`` while in the system's last stage.

    With ``modulo_period`` the system's periodic coordinates (:attr:`ODESystem.periodic`) are
    first moved by whole periods to the copy nearest the ellipsoid's centre, so that settling at
    the equilibrium plus a whole number of periods counts as entering it.
    """
    last = system.n_stages - 1
    if not modulo_period:
        return Event("entered initial region", lambda t, z, stage: ellipsoid.contains(z) & (stage == last),
                     rows=(_inside_rows, (*ellipsoid.tensors(), last)))
    per = torch.zeros(system.dim, dtype=torch.float64)
    for k, p in system.periodic.items():
        per[k] = p
    P, center, level = ellipsoid.tensors()

    def inside(t, z, stage):
        return _inside_rows_wrapped(t, list(z.T), stage, P, center, level, last, per)

    return Event("entered initial region (modulo the periods)", inside,
                 rows=(_inside_rows_wrapped, (P, center, level, last, per)))


def _inside_rows(t, z, stage, P, center, level, last):
    """:func:`region_event`'s condition on rows."""
    return (quadratic_rows([zi - center[i] for i, zi in enumerate(z)], P) <= level) & (stage == last)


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
    """

    labels: np.ndarray
    time_to_region: np.ndarray
    status: np.ndarray
    kind: str
    horizon: float
    fingerprint: str
    level: float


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

    def __call__(self, zz) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zz = torch.as_tensor(zz, dtype=torch.float64)
        # the system's own early exits (pole slips, unreachable angles) prove strict labels; modulo the
        # periods a slip is no failure, so they are left out
        own = () if self.modulo_period else self.system.label_events(self.ellipsoid, self.T)
        events = (region_event(self.system, self.ellipsoid, self.modulo_period), *own)
        n = zz.shape[0]
        labels = np.zeros(n, dtype=bool)
        ttr = np.full(n, np.inf)
        status = np.zeros(n, dtype=np.int8)
        for s in range(0, n, self.chunk):
            part = zz[s : s + self.chunk]
            sol = integrate(self.system, part, 0.0, self.T, method=self.method, rtol=self.rtol, atol=self.atol,
                            dt=self.dt, events=events)
            hit = ((sol.status == int(Status.EVENT)) & (sol.event == 0)).numpy()
            labels[s : s + self.chunk] = hit
            ttr[s : s + self.chunk] = np.where(hit, sol.t.numpy(), np.inf)
            status[s : s + self.chunk] = sol.status.numpy()
        return labels, ttr, status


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
        not used.

    Raises
    ------
    ValueError
        Naming the argument: an unknown ``kind``, a horizon that is not a positive finite
        number (None included), a ``chunk`` that is not a positive integer, bad points.

    Returns
    -------
    LabelResult
    """
    T = _resolve(system, kind, horizon, roa_horizon)
    chunk = positive_int("chunk", chunk)
    zz = system.check_z(z)
    ell = ellipsoid if ellipsoid is not None else lyapunov_ellipsoid(system)
    if modulo_period and not getattr(system, "periodic", None):
        raise ValueError(f"modulo_period=True needs periodic coordinates, and system {system.name!r} declares none "
                         "(ODESystem(..., periodic={index: period}))")
    work = _LabelWork(system, ell, T, method, float(rtol), float(atol), dt, int(chunk), bool(modulo_period))
    n = zz.shape[0]
    labels = np.zeros(n, dtype=bool)
    ttr = np.full(n, np.inf)
    status = np.zeros(n, dtype=np.int8)
    if batch_size is None:
        batch_size = int(chunk) if executor is None else int(min(5000, max(250, -(-n // 4))))
    batch_size = max(1, min(int(batch_size), max(n, 1)))

    def take(lo, hi, got):
        labels[lo:hi], ttr[lo:hi], status[lo:hi] = got
        if on_batch is not None:
            on_batch(lo, hi, LabelResult(*got, kind, T, system.fingerprint, ell.level))
        if progress is not None:
            progress(hi - lo)

    run_batches(work, zz.numpy(), executor, batch_size=batch_size, on_result=take, retries=retries,
                threads=worker_threads)
    return LabelResult(labels, ttr, status, kind, T, system.fingerprint, ell.level)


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
