"""Running a study (:mod:`solvers.studies.design`): every point's clearing windows and CCT in one batched run,
with the stable shares and the ride-through margins a study asks for."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..faults.batch import clearing_windows_many
from ..faults.ride_through import ride_through_many
from ..faults.scenario import fault_scenario, settle_time
from ..plant.model import EquilibriumError, PlantSystem
from .design import Study, StudyError, load_study
from .share import stable_shares
from .table import StudyTable, study_table

__all__ = ["study"]


def study(spec, *, executor=None, progress=None, checkpoint=None) -> StudyTable:
    """Run a study: every point's clearing windows and CCT, batched across points.

    Parameters
    ----------
    spec : Study or path
        A :class:`Study`, or a study file (:func:`load_study`).
    executor : object, optional
        Where the post-fault labelling batches run (:func:`~solvers.label_details`; ``None``: here).
    progress : callable, optional
        ``progress(n)`` as post-fault runs finish.
    checkpoint : path, optional
        A directory for every finished pass of the clearing-time scan
        (:class:`~solvers.faults.passes.PassStore`), and of the ride-through scan in its
        ``ride-through`` folder: a study killed and started again over it resumes both scans and
        gives the same table (stable shares, where asked, are drawn again: deterministic, and no
        scan).

    Returns
    -------
    StudyTable
    """
    s = spec if isinstance(spec, Study) else load_study(spec)
    t0 = time.perf_counter()
    pts = s.points()
    cases = s.cases(pts)
    s.check_memory(2 * cases[0].n)  # the early check counts a case file's top-level converters only
    scenarios, messages = [], []
    for i, c in enumerate(cases):
        try:
            sc = fault_scenario(c)
        except EquilibriumError as exc:  # an outcome of the operating point, not bad input
            scenarios.append(None)
            messages.append(str(exc))
            continue
        except ValueError as exc:
            raise StudyError(f"study {s.name!r}, point {i} ({s.where(pts[i])}): {exc}") from None
        settle = settle_time(sc.post_fault)
        if settle >= s.horizon:
            raise StudyError(f"study {s.name!r}, point {i} ({s.where(pts[i])}): its post-fault inputs become constant "
                             f"{settle:.6g} s after clearing, not before the horizon of "
                             f"{s.horizon:g} s: shorten the ramp or lengthen [clearing] horizon")
        scenarios.append(sc)
        messages.append("")
    run = [sc for sc in scenarios if sc is not None]
    got = iter(clearing_windows_many(run, s.t_max, s.resolution, tol=s.tol, horizon=s.horizon, executor=executor,
                                     progress=progress, checkpoint=checkpoint) if run else [])
    results = [None if sc is None else next(got) for sc in scenarios]
    table = study_table(s, pts, scenarios, results, messages, 0.0)
    if s.share_n:
        ok = [k for k, sc in enumerate(scenarios) if sc is not None]
        share, se = np.full(len(cases), np.nan), np.full(len(cases), np.nan)
        share[ok], se[ok] = stable_shares([PlantSystem(cases[k]) for k in ok], s.share_n, kind=s.share_kind,
                                          seed=s.share_seed, executor=executor, progress=progress)
        table.columns["stable_share"], table.columns["stable_share_se"] = share, se
    if s.profile is not None:
        ok = [k for k, sc in enumerate(scenarios) if sc is not None]
        rides, margin = np.full(len(cases), None, dtype=object), np.full(len(cases), np.nan)  # None: not simulated
        passes = None if checkpoint is None else Path(checkpoint) / "ride-through"
        for k, r in zip(ok, ride_through_many([cases[k] for k in ok], s.profile, max_scale=s.max_scale,
                                              horizon=s.horizon, executor=executor, progress=progress,
                                              checkpoint=passes)):
            rides[k], margin[k] = r.rides_through, np.inf if r.margin is None else r.margin
        table.columns["rides_through"], table.columns["ride_through_margin"] = rides, margin
        table.units["ride_through_margin"] = "-"
    table.seconds = time.perf_counter() - t0
    return table
