"""Reverse-time TLRoA (paper Section III-B): backward trajectories from the initial region.

Points on the surface of ``A_ini`` are integrated backwards over the horizon T.  A point reached
at reverse time ``s <= T`` needs forward time ``s`` to enter ``A_ini``, so it lies in
``TLRoA(T)``; the end points at ``s = T`` lie on its boundary.  For a staged (time-varying)
system the backward runs go from ``t = T`` down to ``t = 0``, so the region is that of ``t = 0``;
there a sample taken on the way (at ``t = T - s > 0``) belongs to the region of time ``T - s``, not
of ``t = 0``, so the interior samples come from runs of their own instead: from the surface at
``t = s`` down to ``t = 0``, for each reverse time ``s`` of the grid no earlier than the last
switch (entering ``A_ini`` counts only once the inputs are constant).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..ode.checks import positive_int, positive_number
from .ellipsoid import Ellipsoid, lyapunov_ellipsoid
from .labels import DEFAULT_HORIZON
from ..ode.integrator import integrate
from ..ode.parallel import DEFAULT_RETRIES, run_batches
from ..ode.status import Status
from ..ode.system import ODESystem

__all__ = ["TLRoAResult", "reverse_time_tlroa"]


@dataclass(frozen=True)
class TLRoAResult:
    """Reverse-time trajectories and what produced them.

    Attributes
    ----------
    initial : ndarray, shape (n, dim)
        Surface points of the initial region the runs started from.
    boundary : ndarray, shape (n_ok, dim)
        End points at reverse time T of the runs that finished (the TLRoA boundary).
    boundary_index : ndarray of int, shape (n_ok,)
        Row of ``initial`` each boundary point came from.
    interior : ndarray, shape (m, dim)
        Trajectory samples at reverse times ``0 < s < T``.
    interior_time : ndarray, shape (m,)
        Their time-to-region ``s`` [s].
    interior_index : ndarray of int, shape (m,)
        Row of ``initial`` each sample came from.
    status : ndarray of int8, shape (n,)
        Per-run :class:`~solvers.ode.status.Status` (``FINISHED`` = reached s = T).
    horizon : float
        T [s].
    level : float
        Level of the initial region.
    fingerprint : str
        The system's fingerprint.
    seed : int
    """

    initial: np.ndarray
    boundary: np.ndarray
    boundary_index: np.ndarray
    interior: np.ndarray
    interior_time: np.ndarray
    interior_index: np.ndarray
    status: np.ndarray
    horizon: float
    level: float
    fingerprint: str
    seed: int

    def summary(self) -> dict:
        """Counts per status and sizes, for reports."""
        codes, counts = np.unique(self.status, return_counts=True)
        return {
            "runs": int(self.initial.shape[0]),
            "boundary_points": int(self.boundary.shape[0]),
            "interior_points": int(self.interior.shape[0]),
            "status": {Status(int(c)).name: int(k) for c, k in zip(codes, counts)},
            "horizon_s": self.horizon,
            "level": self.level,
        }


def reverse_time_tlroa(
    system: ODESystem,
    horizon: float = DEFAULT_HORIZON,
    n_initial: int = 1000,
    *,
    initial=None,
    ellipsoid: Ellipsoid | None = None,
    n_samples: int = 20,
    seed: int = 0,
    method: str = "dopri5",
    rtol: float = 1e-10,
    atol: float = 1e-10,
    executor=None,
    batch_size: int | None = None,
    progress: Callable[[int], object] | None = None,
    retries: int = DEFAULT_RETRIES,
    worker_threads: int | None = 1,
) -> TLRoAResult:
    """Backward integration of initial-region surface points over the horizon.

    Parameters
    ----------
    system : ODESystem
    horizon : float
        T [s].
    n_initial : int
        Number of quasi-uniform surface points (ignored when ``initial`` is given).
    initial : array_like, shape (n, dim), optional
        Explicit start points on the surface (adaptive seeding passes these).
    ellipsoid : Ellipsoid, optional
        The initial region (default level 1e-3).
    n_samples : int
        Interior samples per trajectory, equally spaced in reverse time over ``(0, T)`` (for a
        staged system: those no earlier than the last switch, each from a run of its own).
    seed : int
        Seed of the surface points.
    method, rtol, atol
        Integrator settings.  Backward runs converge onto the region's boundary, where forward
        labels are most sensitive, so the default is tight (1e-10): at 1e-8 about 0.4 % of the
        seed case's samples land on the wrong side of it.
    executor : object, optional
        Where batches of runs go (``None``: here; see :func:`solvers.label_details`).  Runs are
        independent, so the result is the same as in-process, in the same order.
    batch_size : int, optional
        Runs per task (default: about four tasks, at most 2,000 runs each).
    progress : callable, optional
        ``progress(n)`` after each finished batch of ``n`` runs.
    retries : int
        Resubmissions of a failed or lost task.
    worker_threads : int or None
        torch threads in each worker (default 1; ``None``: leave them).
    """
    T = positive_number("horizon [s]", horizon)
    if n_samples < 0:
        raise ValueError(f"n_samples must be >= 0, got {n_samples}")
    ell = ellipsoid if ellipsoid is not None else lyapunov_ellipsoid(system)
    if initial is None:
        n_initial = positive_int("n_initial", n_initial)
        z_ini = ell.sample_surface(int(n_initial), seed=seed)
    else:
        z_ini = system.check_z(initial, "initial").numpy()
    if executor is not None:
        n = len(z_ini)
        work = _ReverseWork(system, ell, T, n_samples, int(seed), method, rtol, atol)
        parts: dict[int, TLRoAResult] = {}

        def take(lo, hi, got):
            parts[lo] = got
            if progress is not None:
                progress(hi - lo)

        size = int(batch_size) if batch_size is not None else int(min(2000, max(1, -(-n // 4))))
        run_batches(work, z_ini, executor, batch_size=max(1, size), on_result=take, retries=retries,
                    threads=worker_threads)
        return _merge(z_ini, [parts[lo] for lo in sorted(parts)], sorted(parts), T, ell, system, seed)
    result = _reverse_here(system, z_ini, ell, T, n_samples, seed, method, rtol, atol)
    if progress is not None:
        progress(len(z_ini))
    return result


@dataclass(frozen=True)
class _ReverseWork:
    """One batch of reverse-time runs from given surface points: picklable, for a worker."""

    system: ODESystem
    ellipsoid: Ellipsoid
    T: float
    n_samples: int
    seed: int
    method: str
    rtol: float
    atol: float

    def __call__(self, z_ini: np.ndarray) -> TLRoAResult:
        return _reverse_here(self.system, z_ini, self.ellipsoid, self.T, self.n_samples, self.seed,
                             self.method, self.rtol, self.atol)


def _merge(z_ini, parts, offsets, T, ell, system, seed) -> TLRoAResult:
    """One result from batches' results (indices shifted by each batch's first row)."""
    dim = system.dim

    def cat(name, empty):
        arrs = [getattr(p, name) for p in parts]
        return np.concatenate(arrs) if arrs else empty

    def idx(name):
        arrs = [getattr(p, name) + lo for p, lo in zip(parts, offsets)]
        return np.concatenate(arrs) if arrs else np.zeros(0, dtype=int)

    return TLRoAResult(
        initial=z_ini, boundary=cat("boundary", np.zeros((0, dim))), boundary_index=idx("boundary_index"),
        interior=cat("interior", np.zeros((0, dim))), interior_time=cat("interior_time", np.zeros(0)),
        interior_index=idx("interior_index"), status=cat("status", np.zeros(0, np.int8)),
        horizon=T, level=ell.level, fingerprint=system.fingerprint, seed=int(seed),
    )


def _reverse_here(system, z_ini, ell, T, n_samples, seed, method, rtol, atol) -> TLRoAResult:
    """The reverse-time runs from ``z_ini`` in this process."""
    s_grid = np.linspace(0.0, T, n_samples + 2)[1:-1]
    if system.n_stages > 1:
        return _staged(system, z_ini, ell, T, s_grid, seed, method, rtol, atol)
    sol = integrate(
        system, z_ini, T, 0.0, method=method, rtol=rtol, atol=atol,
        t_eval=(T - s_grid) if n_samples else None,
    )
    status = sol.status.numpy()
    # a run whose end point is no longer a representable state (|w| rounded to wmax) has no
    # usable boundary point; it keeps its interior samples
    ok = (status == int(Status.FINISHED)) & system.is_state(sol.z).numpy()
    if n_samples:
        ze_t = sol.z_eval  # (n, m, dim), NaN after a run stopped
        valid = system.is_state(ze_t.reshape(-1, system.dim)).reshape(ze_t.shape[:2]).numpy()
        ze = ze_t.numpy()
        rows, cols = np.nonzero(valid)
        interior = ze[rows, cols]
        interior_time = s_grid[cols]
        interior_index = rows
    else:
        interior = np.zeros((0, system.dim))
        interior_time = np.zeros(0)
        interior_index = np.zeros(0, dtype=int)
    return TLRoAResult(
        initial=z_ini,
        boundary=sol.z.numpy()[ok],
        boundary_index=np.nonzero(ok)[0],
        interior=interior,
        interior_time=interior_time,
        interior_index=interior_index,
        status=status,
        horizon=T,
        level=ell.level,
        fingerprint=system.fingerprint,
        seed=int(seed),
    )


def _staged(system, z_ini, ell, T, s_grid, seed, method, rtol, atol) -> TLRoAResult:
    """Reverse-time TLRoA of a time-varying system: the region at ``t = 0``.

    Boundary: runs from ``t = T`` to 0.  Interior: for every surface point and every grid time
    ``s >= t_settle`` (the last switch), a run from ``t = s`` to 0 in one batch; its end point
    enters ``A_ini`` at time ``s`` in the last stage, so it lies in ``TLRoA(T)`` of ``t = 0``.
    """
    n = z_ini.shape[0]
    t_settle = float(system.switch_times[-1])
    s_use = s_grid[s_grid >= t_settle]
    m = len(s_use)
    starts = np.concatenate([np.full(n, T), np.repeat(s_use[None, :], n, 0).reshape(-1)])
    z_all = np.concatenate([z_ini, np.repeat(z_ini, m, 0)]) if m else z_ini
    sol = integrate(system, z_all, starts, 0.0, method=method, rtol=rtol, atol=atol)
    status_all = sol.status.numpy()
    fin = (status_all == int(Status.FINISHED)) & system.is_state(sol.z).numpy()
    status = status_all[:n]
    ok = fin[:n]
    rows = np.repeat(np.arange(n), m)
    keep = fin[n:]
    return TLRoAResult(
        initial=z_ini,
        boundary=sol.z.numpy()[:n][ok],
        boundary_index=np.nonzero(ok)[0],
        interior=sol.z.numpy()[n:][keep],
        interior_time=np.tile(s_use, n)[keep],
        interior_index=rows[keep],
        status=status,
        horizon=T,
        level=ell.level,
        fingerprint=system.fingerprint,
        seed=int(seed),
    )
