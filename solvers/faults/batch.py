"""Clearing windows of many plant faults at once: one batched run per family of operating points.

:func:`clearing_windows` answers one fault of one plant.  A study asks the same of hundreds of
operating points and controller settings; :func:`clearing_windows_many` answers them together.
The scenarios are grouped into :class:`~solvers.plant.family.PlantFamily` s (members that share
their switching instants), and for each group

* one fault-on integration carries every member from its own pre-fault state, sampled every
  ``step`` (the samples of :func:`fault_on_samples`, per member);
* every pass of the scan is one post-fault labelling batch over all members and their clearing
  times: the grid first, then each refinement pass of every member's open brackets
  (:func:`~solvers.faults.edges.refine_edges_many`).

Each member's samples, clearing times, switch map and labels are those a call of
:func:`clearing_windows` on it alone makes, and its rows take the steps that call takes (the
member column is a parameter, not integrated), so its result is the same up to round-off
(tests/solvers/faults/test_batch.py: the same CCTs, windows and evaluated clearing times).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ..ode.checks import positive_int
from ..ode.integrator import integrate
from ..ode.parallel import check_executor
from ..ode.status import Status
from ..ode.system import DTYPE
from ..plant.family import PlantFamily, family_key, group_by_family
from ..plant.model import PlantSystem
from ..region.labels import ROA_HORIZON, label_details
from .clearing import (CLEARING_ATOL, CLEARING_RTOL, FAULT_ON_H_MAX, ClearingResult,
                       FaultOnSamples, Outcomes, check_resolution, check_seconds, clearing_grid, clearing_result,
                       sample_times)
from .passes import PassStore, scan_edges, split_rows
from .scenario import FaultOnSystem, FaultScenario

__all__ = ["clearing_windows_many", "family_groups"]


def _check_plant_scenarios(scenarios) -> list[FaultScenario]:
    out = list(scenarios)
    for k, sc in enumerate(out):
        if not (isinstance(sc, FaultScenario) and isinstance(sc.fault_on, FaultOnSystem)
                and isinstance(sc.post_fault, PlantSystem) and not isinstance(sc.post_fault, PlantFamily)):
            raise TypeError(f"scenario {k}: clearing_windows_many takes plant fault scenarios (fault_scenario(case)), "
                            f"got {type(sc).__name__}; clearing_windows takes any pair of systems")
    return out


def family_groups(scenarios: Sequence[FaultScenario]) -> list[list[int]]:
    """Indices of ``scenarios`` grouped so that each group's plants make one family (the same number of
    converters, frequency, PLL limits and fault-on and post-fault switching instants), in first-seen order."""
    return group_by_family((family_key(sc.post_fault), family_key(sc.fault_on)) for sc in scenarios)


def _fault_on_samples(group: list[FaultScenario], fo: PlantFamily, t: np.ndarray, rtol: float,
                      atol: float) -> list[FaultOnSamples]:
    """Every member's fault-on trajectory from one family run, as :func:`fault_on_samples` takes it alone."""
    starts = fo.points(torch.as_tensor(np.stack([sc.start for sc in group]), dtype=DTYPE), torch.arange(len(group)))
    sol = integrate(fo, starts, 0.0, float(t[-1]), rtol=rtol, atol=atol, h_max=FAULT_ON_H_MAX, t_eval=t,
                    escape=False)
    z = sol.z_eval                                       # (members, samples, 2n + 1)
    flat = z.reshape(-1, fo.dim)
    ok = fo.is_state(torch.nan_to_num(flat, nan=0.0)) & torch.isfinite(flat).all(1)
    dz = torch.full_like(flat, float("nan"))
    if bool(ok.any()):
        dz[ok] = fo.vector_field(flat[ok])
    dz = dz.reshape(z.shape)
    return [FaultOnSamples(t, z[v, :, :-1].contiguous(), dz[v, :, :-1].contiguous()) for v in range(len(group))]


def clearing_windows_many(
    scenarios: Sequence[FaultScenario],
    t_max: float,
    resolution: float,
    *,
    tol: float = 1e-4,
    points_per_pass: int = 9,
    horizon: float = ROA_HORIZON,
    rtol: float = CLEARING_RTOL,
    atol: float = CLEARING_ATOL,
    step: float = 1e-3,
    executor=None,
    progress=None,
    checkpoint=None,
) -> list[ClearingResult]:
    """:func:`~solvers.faults.clearing.clearing_windows` of every scenario, batched across scenarios.

    Parameters
    ----------
    scenarios : sequence of FaultScenario
        Plant fault scenarios (:func:`~solvers.faults.scenario.fault_scenario`).
    t_max, resolution, tol, points_per_pass, horizon, rtol, atol
        As :func:`~solvers.faults.clearing.clearing_windows` [s], the same for every scenario.
    step : float
        Spacing of the fault-on samples [s] (as :func:`fault_on_samples`).
    executor : object, optional
        Where the post-fault labelling batches run (:func:`~solvers.label_details`).
    progress : callable, optional
        ``progress(n)`` as post-fault runs finish.
    checkpoint : path, optional
        A directory where every finished pass is written (:class:`~solvers.faults.passes.PassStore`);
        a run started again over it resumes where the last one stopped, with the same result.

    Returns
    -------
    list of ClearingResult
        In the order of ``scenarios``.
    """
    t_max, resolution, tol, step = check_seconds(t_max=t_max, resolution=resolution, tol=tol, step=step)
    check_resolution(t_max, resolution)
    points_per_pass = positive_int("points_per_pass", points_per_pass)
    check_executor(executor)
    scs = _check_plant_scenarios(scenarios)
    grid = clearing_grid(t_max, resolution)
    t = sample_times(t_max, step, max((sc.fault_on.dim for sc in scs), default=1))
    store = None if checkpoint is None else PassStore(checkpoint, PassStore.key_of(
        scs, t_max=t_max, resolution=resolution, tol=tol, points_per_pass=points_per_pass, horizon=horizon, rtol=rtol,
        atol=atol, step=step))
    results: list[ClearingResult | None] = [None] * len(scs)
    for g, idx in enumerate(family_groups(scs)):
        group = [scs[k] for k in idx]
        family: dict = {}

        def simulate(tcs) -> list[Outcomes]:
            if not family:  # the family and its fault-on run, once a pass needs simulating
                family["post"] = PlantFamily([sc.post_fault for sc in group])
                family["ell"] = family["post"].ellipsoid([sc.ellipsoid for sc in group])
                family["samples"] = _fault_on_samples(group, PlantFamily([sc.fault_on for sc in group]), t, rtol,
                                                      atol)
            return _outcomes(group, family["samples"], family["post"], family["ell"], tcs, horizon=horizon, rtol=rtol,
                             atol=atol, executor=executor, progress=progress)

        first, refined = scan_edges(grid, len(group), simulate, tol, points_per_pass, store=store,
                                    name=f"family{g:04d}")
        for k, sc, out, (tt, yy, n_ref) in zip(idx, group, first, refined):
            results[k] = clearing_result(grid, out, tt, yy, n_ref, t_max=t_max, resolution=resolution, tol=tol,
                                         horizon=horizon, n_fault_on_runs=1, name=sc.name)
    return results


def label_post_fault(post: PlantFamily, ell, z: torch.Tensor, member: torch.Tensor, *, horizon, rtol, atol, executor,
                     progress=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``roa`` labels of post-fault states ``z`` ``(batch, 2n)`` of the family's members ``member``, one batch.

    Returns ``(stable, status, time_to_region)``; a row that is no state (NaN, ``|w| >= wmax``) is
    not stable, with status ``NONFINITE``.
    """
    m = z.shape[0]
    stable = np.zeros(m, bool)
    status = np.full(m, int(Status.NONFINITE), np.int8)
    ttr = np.full(m, np.inf)
    if m:
        pts = post.points(torch.nan_to_num(z, nan=0.0), member)
        ok = (torch.isfinite(z).all(1) & post.is_state(pts)).numpy()
        if ok.any():
            r = label_details(post, pts[torch.as_tensor(ok)], kind="roa", roa_horizon=horizon, ellipsoid=ell,
                              rtol=rtol, atol=atol, executor=executor, progress=progress,
                              batch_size=None if executor is not None or progress is None else 20_000)
            stable[ok], status[ok], ttr[ok] = r.labels, r.status, r.time_to_region
    return stable, status, ttr


def _outcomes(group, samples, post: PlantFamily, ell, tcs, *, horizon, rtol, atol, executor,
              progress) -> list[Outcomes]:
    """:func:`~solvers.faults.clearing.clearing_outcomes` of every member at its own clearing times, one batch."""
    tcs = [np.asarray(tc, dtype=np.float64).reshape(-1) for tc in tcs]
    parts, members = [], []
    for v, (sc, s, tc) in enumerate(zip(group, samples, tcs)):
        if len(tc):
            parts.append(sc.to_post_fault(s.at(tc), torch.as_tensor(tc, dtype=DTYPE)))
            members.append(torch.full((len(tc),), v))
    z = torch.cat(parts) if parts else torch.zeros((0, post.dim - 1), dtype=DTYPE)
    member = torch.cat(members) if members else torch.zeros(0, dtype=torch.long)
    stable, status, ttr = label_post_fault(post, ell, z, member, horizon=horizon, rtol=rtol, atol=atol,
                                           executor=executor, progress=progress)
    return [Outcomes(*part) for part in split_rows(tcs, np.concatenate(tcs) if tcs else np.zeros(0), stable, status,
                                                   ttr, z.numpy())]
