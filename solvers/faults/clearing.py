"""Ground-truth clearing times: for which fault durations does the plant resynchronise?

For a clearing time tc the fault-on system runs from the fault's start point to tc, the state
crosses the switch (:meth:`~solvers.faults.scenario.FaultScenario.to_post_fault`) and the post-fault
system runs from its own t = 0.  The fault counts as cleared in time (stable) when the
post-fault trajectory enters A_ini once the post-fault inputs have become constant, within
``horizon`` (10 s) of clearing; a trajectory that settles a pole away is not stable (the
``roa`` label of :mod:`solvers.region.labels`).

Everything is batched: one fault-on run, sampled every 1 ms with its time derivative
(:class:`FaultOnSamples`: states between samples by cubic Hermite interpolation), gives the
fault-on states at every clearing time; all the post-fault runs of a pass are one batch.  Each
change of outcome between neighbouring clearing times is then refined by batched bracketing:
every pass puts ``points_per_pass`` clearing times inside every bracket still wider than ``tol``
and simulates them together (one post-fault batch, no new fault-on run), so a 10 ms grid reaches
0.1 ms in two passes.  A stable set of clearing
times can have several windows (a fault-on trajectory can leave the region and come back).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
import torch

from ..plant.case import PlantCase
from ..ode.checks import positive_int
from ..ode.parallel import check_executor
from .edges import refine_edges
from .scenario import FaultScenario, fault_scenario
from ..ode.integrator import hermite, integrate
from ..region.labels import ROA_HORIZON, label_details
from ..ode.status import Status
from ..ode.system import DTYPE

__all__ = ["ClearingResult", "FaultOnSamples", "clearing_windows", "clearing_outcomes", "critical_clearing_time",
           "fault_on_samples", "fault_on_trajectory", "CLEARING_RTOL", "CLEARING_ATOL", "MAX_FAULT_ON_SAMPLES",
           "MAX_CLEARING_TIMES"]

#: Tolerances of the ground-truth runs: an edge resolved to 0.1 ms needs post-fault labels that
#: are right for states 1e-4 s of fault-on motion from the region's boundary.
CLEARING_RTOL = 1e-8
CLEARING_ATOL = 1e-8


def _as_scenario(case_or_scenario) -> FaultScenario:
    if isinstance(case_or_scenario, FaultScenario):
        return case_or_scenario
    if isinstance(case_or_scenario, PlantCase):
        return fault_scenario(case_or_scenario)
    if isinstance(case_or_scenario, tuple) and len(case_or_scenario) == 2:
        return FaultScenario(*case_or_scenario)
    raise TypeError(
        "clearing_windows needs a PlantCase with a fault, a FaultScenario or a (fault_on, post_fault) pair, "
        f"got {type(case_or_scenario).__name__}"
    )


#: Largest step of the fault-on run [s]: its states at tc come from the cubic Hermite dense output,
#: whose error grows as h^4 (a seed fault-on run takes 0.24 s steps at 1e-8 and is then off by 1e-4).
FAULT_ON_H_MAX = 0.01


def fault_on_trajectory(scenario: FaultScenario, t, *, rtol: float = CLEARING_RTOL, atol: float = CLEARING_ATOL,
                        h_max: float = FAULT_ON_H_MAX):
    """Fault-on states at times ``t`` (one run, dense output) [s] -> ``(batch, dim)`` tensor, and the run.

    Parameters
    ----------
    scenario : FaultScenario
    t : array_like, shape (m,)
        Non-negative times since fault inception [s], any order.
    rtol, atol : float
        Integrator tolerances.
    h_max : float
        Largest step [s] (bounds the dense-output error).

    Returns
    -------
    z : torch.Tensor, shape (m, dim)
        States in the order of ``t`` (NaN after the run stopped early).
    solution : Solution
    """
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    order = np.argsort(tt, kind="stable")
    ts = tt[order]
    sol = integrate(scenario.fault_on, scenario.start, 0.0, float(ts[-1]) if len(ts) else 0.0,
                    rtol=rtol, atol=atol, h_max=h_max, t_eval=ts, escape=False)
    z = torch.empty((len(tt), scenario.fault_on.dim), dtype=DTYPE)
    z[torch.as_tensor(order)] = sol.z_eval[0]
    return z, sol


#: Most clearing times of one ground-truth grid (120,001, a 10 us grid over 1.2 s, took 48 s here).
MAX_CLEARING_TIMES = 1_000_001
#: Most samples of one fault-on trajectory (30 minutes of fault at 1 ms; 2 x 115 MB at d = 4).
MAX_FAULT_ON_SAMPLES = 1_800_001


@dataclass
class FaultOnSamples:
    """The fault-on trajectory sampled every ``step``, with dz/dt for interpolation.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Times since fault inception [s], ``0, step, 2 step, ...``.
    z, dz : torch.Tensor, shape (m, dim)
        Fault-on states (analysis coordinates) and their time derivatives (NaN after the run
        stopped or where a state is no state of the fault-on system).
    seconds : float
        Time the solver run and the mapping across the switch took [s].
    z_post : torch.Tensor, shape (m, dim), optional
        The states mapped across the clearing switch (post-fault states at t = 0 for clearing
        at each ``t``), computed once with the run.
    dz_post : torch.Tensor, shape (m, dim), optional
        Their derivatives along ``t`` (second-order differences of ``z_post``), for
        :meth:`post_at`.
    """

    t: np.ndarray
    z: torch.Tensor
    dz: torch.Tensor
    seconds: float = 0.0
    z_post: torch.Tensor | None = None
    dz_post: torch.Tensor | None = None

    @property
    def t_max(self) -> float:
        """The last sampled time [s]."""
        return float(self.t[-1])

    def covers(self, tc) -> bool:
        """Whether every time of ``tc`` [s] lies within the samples."""
        tc = np.asarray(tc, dtype=np.float64).reshape(-1)
        return not len(tc) or bool(tc.min() >= self.t[0] - 1e-12 and tc.max() <= self.t[-1] * (1 + 1e-12) + 1e-12)

    def at(self, tc) -> torch.Tensor:
        """Fault-on states at times ``tc`` [s] (cubic Hermite between samples), ``(len(tc), dim)``.

        Raises
        ------
        ValueError
            For a time outside ``[0, t_max]`` (the samples do not reach it).
        """
        return self._hermite(self.z, self.dz, tc)

    def post_at(self, tc) -> torch.Tensor:
        """Post-fault states at t = 0 for clearing at ``tc`` [s]: cubic Hermite of :attr:`z_post`.

        Far cheaper than mapping :meth:`at` across the switch (no Newton solve); at 1 ms samples of
        the seed fault the two agree to 1e-10 rad in the angles and 2e-6 rad/s in the frequencies
        (``tests/solvers/faults/test_clearing.py``).
        """
        if self.z_post is None or self.dz_post is None:
            raise ValueError("these samples were taken without the clearing map (fault_on_samples(transfer=True))")
        return self._hermite(self.z_post, self.dz_post, tc)

    def _hermite(self, z: torch.Tensor, dz: torch.Tensor, tc) -> torch.Tensor:
        """Rows of ``z`` (with derivatives ``dz``) at times ``tc`` [s]; a ``ValueError`` outside the samples."""
        tc = np.asarray(tc, dtype=np.float64).reshape(-1)
        if not self.covers(tc):
            raise ValueError(f"clearing times {tc.min():g} .. {tc.max():g} s lie outside the fault-on samples "
                             f"({self.t[0]:g} .. {self.t[-1]:g} s)")
        m = len(self.t)
        tc = np.clip(tc, self.t[0], self.t[-1])
        h = self.t[1] - self.t[0] if m > 1 else 1.0
        k = np.clip(np.floor((tc - self.t[0]) / h + 1e-9).astype(int), 0, max(m - 2, 0))
        s = torch.as_tensor(np.clip((tc - self.t[k]) / h, 0.0, 1.0), dtype=DTYPE)
        kk = torch.as_tensor(k)
        k1 = (kk + 1).clamp_max(m - 1)
        return hermite(z[kk], dz[kk], z[k1], dz[k1], torch.full_like(s, h), s)


def _derivative(z: torch.Tensor, h: float) -> torch.Tensor:
    """d z / d t of rows sampled every ``h`` [s]: central differences, second-order one-sided at the ends."""
    d = torch.empty_like(z)
    if z.shape[0] < 3:
        d[:] = (z[-1] - z[0]) / max(h * (z.shape[0] - 1), h)
        return d
    d[1:-1] = (z[2:] - z[:-2]) / (2 * h)
    d[0] = (-3 * z[0] + 4 * z[1] - z[2]) / (2 * h)
    d[-1] = (3 * z[-1] - 4 * z[-2] + z[-3]) / (2 * h)
    return d


def sample_times(t_max: float, step: float, dim: int) -> np.ndarray:
    """The fault-on sample times ``0, step, ...`` reaching ``t_max`` [s], checked (states of ``dim`` coordinates).

    Raises
    ------
    ValueError
        For a ``step`` or ``t_max`` that is not a positive finite number, ``t_max < step``, or more
        than :data:`MAX_FAULT_ON_SAMPLES` samples (the message says how many).
    """
    (step,) = check_seconds(step=step)
    (t_max,) = check_seconds(t_max=t_max)
    if t_max < step:
        raise ValueError(f"t_max ({t_max:g} s) must be at least step ({step:g} s)")
    n = int(math.ceil(t_max / step - 1e-9)) + 1
    if n > MAX_FAULT_ON_SAMPLES:
        raise ValueError(
            f"t_max = {t_max:g} s needs {n:,} fault-on samples at {step * 1e3:g} ms "
            f"({n * dim * 16 / 1e9:.1f} GB), "
            f"more than {MAX_FAULT_ON_SAMPLES:,}: ask for a shorter t_max or a coarser step"
        )
    return np.arange(n) * step


def fault_on_samples(scenario, t_max: float, step: float = 1e-3, *, rtol: float = CLEARING_RTOL,
                     atol: float = CLEARING_ATOL, transfer: bool = True) -> FaultOnSamples:
    """One fault-on run sampled every ``step`` up to (at least) ``t_max`` [s].

    Parameters
    ----------
    scenario : FaultScenario or PlantCase
    t_max : float
        Last clearing time needed [s]; the samples reach the first multiple of ``step`` at or
        after it.
    step : float
        Sample spacing [s] (1 ms: the Hermite interpolant between samples is then far below the
        run's tolerance).
    rtol, atol : float
        Integrator tolerances.
    transfer : bool
        Also map every sample across the clearing switch (:attr:`FaultOnSamples.z_post`).

    Raises
    ------
    ValueError
        For a ``step`` or ``t_max`` that is not a positive finite number, ``t_max < step``, or more
        than :data:`MAX_FAULT_ON_SAMPLES` samples (the message says how many).
    """
    import time

    sc = _as_scenario(scenario)
    t = sample_times(t_max, step, sc.fault_on.dim)
    t0 = time.perf_counter()
    z, _ = fault_on_trajectory(sc, t, rtol=rtol, atol=atol)
    ok = sc.fault_on.is_state(z)
    dz = torch.full_like(z, float("nan"))
    if bool(ok.any()):
        dz[ok] = sc.fault_on.vector_field(z[ok])
    z_post = sc.to_post_fault(z, torch.as_tensor(t, dtype=DTYPE)) if transfer else None
    dz_post = _derivative(z_post, step) if transfer else None
    return FaultOnSamples(t, z, dz, time.perf_counter() - t0, z_post, dz_post)


@dataclass(frozen=True)
class Outcomes:
    """Outcome of clearing at each of a set of clearing times.

    Attributes
    ----------
    t_clear : ndarray, shape (m,)
        Clearing times [s].
    stable : ndarray of bool, shape (m,)
    status : ndarray of int8, shape (m,)
        :class:`~solvers.ode.status.Status` of each post-fault run (``NONFINITE`` where the fault-on
        state at tc is no state of the post-fault system).
    time_to_region : ndarray, shape (m,)
        Time after clearing at which A_ini was entered [s] (inf if not).
    z_post : ndarray, shape (m, dim)
        Post-fault initial states (analysis coordinates).
    """

    t_clear: np.ndarray
    stable: np.ndarray
    status: np.ndarray
    time_to_region: np.ndarray
    z_post: np.ndarray


def clearing_outcomes(scenario, t_clear, *, horizon: float = ROA_HORIZON, rtol: float = CLEARING_RTOL,
                      atol: float = CLEARING_ATOL, executor=None, samples: FaultOnSamples | None = None,
                      progress=None) -> Outcomes:
    """Simulate clearing at each of ``t_clear``: the fault-on states, then one post-fault batch.

    Parameters
    ----------
    scenario : FaultScenario or PlantCase
    t_clear : array_like, shape (m,)
        Clearing times [s], >= 0.
    horizon : float
        Post-fault time within which A_ini must be entered [s].
    rtol, atol : float
        Integrator tolerances (fault-on and post-fault runs).
    executor : object, optional
        Where the post-fault batch runs (:func:`~solvers.label_details`; ``None``: here).
    samples : FaultOnSamples, optional
        The fault-on trajectory of ``scenario`` (:func:`fault_on_samples`): where it reaches the
        largest clearing time its states are interpolated instead of a new fault-on run.
    progress : callable, optional
        ``progress(n)`` as each batch of ``n`` post-fault runs finishes (a progress bar's ``update``).
    """
    sc = _as_scenario(scenario)
    tc = np.asarray(t_clear, dtype=np.float64).reshape(-1)
    m, dim = len(tc), sc.post_fault.dim
    stable = np.zeros(m, bool)
    status = np.full(m, int(Status.NONFINITE), np.int8)
    ttr = np.full(m, np.inf)
    zp = np.full((m, dim), np.nan)
    if m == 0:
        return Outcomes(tc, stable, status, ttr, zp)
    if np.any(tc < 0) or not np.all(np.isfinite(tc)):
        raise ValueError("t_clear must be finite and >= 0")
    if samples is not None and samples.covers(tc):
        z_fo = samples.at(tc)
    else:
        z_fo = fault_on_trajectory(sc, tc, rtol=rtol, atol=atol)[0]
    z_post = sc.to_post_fault(z_fo, torch.as_tensor(tc, dtype=DTYPE))
    ok = sc.post_fault.is_state(z_post).numpy()
    zp[:] = z_post.numpy()
    if ok.any():
        r = label_details(sc.post_fault, z_post[torch.as_tensor(ok)], kind="roa", roa_horizon=horizon,
                          ellipsoid=sc.ellipsoid, rtol=rtol, atol=atol, executor=executor, progress=progress,
                          batch_size=None if executor is not None or progress is None else 20_000)
        stable[ok], status[ok], ttr[ok] = r.labels, r.status, r.time_to_region
    return Outcomes(tc, stable, status, ttr, zp)


@dataclass
class ClearingResult:
    """Stable clearing times of a fault, on a grid and with refined window edges.

    Attributes
    ----------
    t_clear : ndarray, shape (m,)
        The grid ``0, resolution, ..., t_max`` [s].
    stable : ndarray of bool, shape (m,)
        Outcome at each grid clearing time.
    status : ndarray of int8, shape (m,)
        Post-fault run :class:`~solvers.ode.status.Status` per grid clearing time.
    time_to_region : ndarray, shape (m,)
        Post-fault time to enter A_ini [s] (inf if not).
    windows : list of (float, float)
        Stable clearing-time windows ``(start, end)`` [s]: the first and last clearing times
        simulated stable, each within ``tol`` of an unstable one (or at 0 / t_max).
    brackets : list of (float, float, str)
        Each refined edge: ``(stable side, unstable side, "exit" | "entry")`` [s].
    cct : float or None
        End of the stable window that starts at tc = 0 [s] (:func:`critical_clearing_time`): 0.0
        when clearing at once is already unstable; None when every clearing time up to t_max is
        stable (the CCT lies beyond t_max).
    t_max, resolution, tol, horizon : float
        What produced it [s].
    n_simulations : int
        Post-fault runs (one per clearing time simulated, grid and refinement).
    n_fault_on_runs : int
        Fault-on runs made here (one; none when the caller's samples were used).
    evaluated_t, evaluated_stable : ndarray
        Every clearing time simulated and its outcome, sorted by time.
    """

    t_clear: np.ndarray
    stable: np.ndarray
    status: np.ndarray
    time_to_region: np.ndarray
    windows: list
    brackets: list
    cct: float | None
    t_max: float
    resolution: float
    tol: float
    horizon: float
    n_simulations: int
    n_fault_on_runs: int
    evaluated_t: np.ndarray = field(repr=False)
    evaluated_stable: np.ndarray = field(repr=False)
    name: str = "fault"

    @property
    def stable_up_to_t_max(self) -> bool:
        """True when every clearing time simulated up to t_max is stable (no CCT within t_max)."""
        return bool(self.evaluated_stable.all())

    def status_counts(self) -> dict[str, int]:
        """Grid clearing times per post-fault status name."""
        codes, counts = np.unique(self.status, return_counts=True)
        return {Status(int(c)).name: int(k) for c, k in zip(codes, counts)}

    def summary(self) -> str:
        """Plain-text summary: CCT, windows, simulations."""
        ms = 1e3
        lines = [f"fault {self.name}: clearing times 0 .. {self.t_max * ms:.1f} ms, grid {self.resolution * ms:g} ms, "
                 f"edges to {self.tol * ms:g} ms"]
        lines += cct_lines(self.cct, self.windows, self.t_max)
        lines.append(f"{self.n_simulations} post-fault simulations from one fault-on run; "
                     f"grid statuses {self.status_counts()}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.summary()


def check_seconds(**durations) -> tuple[float, ...]:
    """Each keyword value as a positive finite float [s], in order; a ``ValueError`` naming it otherwise.

    A string is not a number here (``"0.1"`` is refused, not read as 0.1).
    """
    vals = []
    for nm, v in durations.items():
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Real, np.floating, np.integer)):
            raise ValueError(f"{nm} must be a number [s], got {v!r}")
        x = float(v)
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"{nm} must be positive and finite [s], got {v!r}")
        vals.append(x)
    return tuple(vals)


def check_resolution(t_max: float, resolution: float) -> None:
    """A scan step no longer than the scan: ``resolution <= t_max`` [s]."""
    if resolution > t_max:
        raise ValueError(f"resolution ({resolution:g} s) must not exceed t_max ({t_max:g} s)")


def windows_from(t: np.ndarray, y: np.ndarray) -> list[tuple[float, float]]:
    """Runs of True in a sorted sequence of clearing times -> ``[(first, last), ...]`` [s]."""
    y = np.asarray(y, bool)
    if not len(y):
        return []
    edge = np.diff(np.concatenate([[False], y, [False]]).astype(np.int8))
    first, last = np.nonzero(edge == 1)[0], np.nonzero(edge == -1)[0] - 1
    t = np.asarray(t, float)
    return [(float(t[a]), float(t[b])) for a, b in zip(first, last)]


def critical_clearing_time(t: np.ndarray, y: np.ndarray) -> float | None:
    """The CCT of outcomes ``y`` at sorted clearing times ``t`` [s]: the one rule of the project.

    The CCT is the end of the stable window that starts at tc = 0 (the last clearing time before
    the first unstable one); 0.0 when clearing at tc = 0 is already unstable (however many stable
    windows follow); None when every clearing time is stable (the CCT lies beyond the last one).
    """
    y = np.asarray(y, bool)
    if len(y) == 0 or y.all():
        return None
    first_bad = int(np.argmin(y))
    return 0.0 if first_bad == 0 else float(np.asarray(t, float)[first_bad - 1])


def cct_lines(cct: float | None, windows, t_max: float) -> list[str]:
    """The CCT and the stable windows as text lines [ms] (the summaries of every CCT result)."""
    ms = 1e3
    if cct is None:
        lines = [f"CCT: stable for every clearing time up to t_max = {t_max * ms:.1f} ms "
                 "(no critical clearing time within t_max)"]
    elif not windows:
        lines = ["CCT: 0.0 ms: no clearing time is stable"]
    elif cct == 0.0:
        lines = ["CCT: 0.0 ms: clearing at once (tc = 0) is already unstable; the stable windows below "
                 "open later"]
    else:
        lines = [f"CCT: {cct * ms:.1f} ms"]
    for k, (a, b) in enumerate(windows):
        end = " (t_max)" if b >= t_max else ""
        lines.append(f"stable window {k + 1}: {a * ms:.1f} .. {b * ms:.1f} ms{end}")
    return lines


def clearing_windows(
    case_or_scenario,
    t_max: float,
    resolution: float,
    *,
    tol: float = 1e-4,
    points_per_pass: int = 9,
    horizon: float = ROA_HORIZON,
    rtol: float = CLEARING_RTOL,
    atol: float = CLEARING_ATOL,
    executor=None,
    samples: FaultOnSamples | None = None,
    progress=None,
) -> ClearingResult:
    """Ground-truth stable clearing times and CCT by batched simulation.

    Parameters
    ----------
    case_or_scenario : PlantCase, FaultScenario or (ODESystem, ODESystem)
        A plant case with a ``[fault]`` table (:func:`~solvers.faults.scenario.fault_scenario`), or any
        fault-on / post-fault pair.
    t_max : float
        Largest clearing time [s].
    resolution : float
        Grid step of the clearing times [s], at most ``t_max``.
    tol : float
        Width to which each window edge is bracketed [s] (0.1 ms).
    points_per_pass : int
        Clearing times added inside each open bracket per refinement pass.
    horizon : float
        Post-fault time within which A_ini must be entered [s].
    rtol, atol : float
        Integrator tolerances.
    executor : object, optional
        Where the post-fault labelling batches run (:func:`~solvers.label_details`).
    samples : FaultOnSamples, optional
        The scenario's fault-on trajectory up to ``t_max`` (default: one run,
        :func:`fault_on_samples`), shared by the grid and every refinement pass.
    progress : callable, optional
        ``progress(n)`` as post-fault runs finish (grid and refinement).

    Returns
    -------
    ClearingResult

    Raises
    ------
    ValueError
        For a non-positive ``t_max``, ``resolution`` or ``tol``, ``resolution > t_max``, or a grid
        of more than :data:`MAX_CLEARING_TIMES` clearing times.
    CaseError
        For a plant case without a fault.
    """
    t_max, resolution, tol = check_seconds(t_max=t_max, resolution=resolution, tol=tol)
    check_resolution(t_max, resolution)
    points_per_pass = positive_int("points_per_pass", points_per_pass)
    check_executor(executor)
    sc = _as_scenario(case_or_scenario)
    grid = clearing_grid(t_max, resolution)
    runs = 0
    if samples is None:
        samples = fault_on_samples(sc, t_max, rtol=rtol, atol=atol, transfer=False)
        runs = 1
    kw = dict(horizon=horizon, rtol=rtol, atol=atol, executor=executor, samples=samples, progress=progress)
    out = clearing_outcomes(sc, grid, **kw)
    t, y, n_ref, passes = refine_edges(lambda tc: clearing_outcomes(sc, tc, **kw).stable, grid, out.stable, tol,
                                       points_per_pass)
    return clearing_result(grid, out, t, y, n_ref, t_max=t_max, resolution=resolution, tol=tol, horizon=horizon,
                           n_fault_on_runs=runs, name=sc.name)


def clearing_grid(t_max: float, resolution: float) -> np.ndarray:
    """The clearing times of a ground-truth scan: ``0, resolution, ...`` and ``t_max`` [s], checked."""
    n = int(math.floor(t_max / resolution + 1e-9)) + 1
    if n > MAX_CLEARING_TIMES:
        raise ValueError(f"a {resolution * 1e3:g} ms grid up to {t_max:g} s is {n:,} post-fault simulations, more "
                         f"than {MAX_CLEARING_TIMES:,}: take a coarser resolution (the edges are refined to tol "
                         "anyway)")
    grid = np.arange(n) * resolution
    if t_max - grid[-1] > 1e-12 * t_max:
        grid = np.append(grid, t_max)
    return grid


def clearing_result(grid, out: Outcomes, t, y, n_ref: int, *, t_max: float, resolution: float, tol: float,
                    horizon: float, n_fault_on_runs: int, name: str) -> ClearingResult:
    """A :class:`ClearingResult` from the grid's outcomes and every evaluated clearing time (sorted)."""
    brackets = []
    for k in np.nonzero(y[1:] != y[:-1])[0]:
        if y[k]:
            brackets.append((float(t[k]), float(t[k + 1]), "exit"))
        else:
            brackets.append((float(t[k + 1]), float(t[k]), "entry"))
    return ClearingResult(
        t_clear=grid, stable=out.stable, status=out.status, time_to_region=out.time_to_region,
        windows=windows_from(t, y), brackets=brackets, cct=critical_clearing_time(t, y), t_max=t_max,
        resolution=resolution, tol=tol, horizon=float(horizon), n_simulations=len(grid) + n_ref,
        n_fault_on_runs=n_fault_on_runs, evaluated_t=t, evaluated_stable=y, name=name,
    )
