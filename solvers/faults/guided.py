"""Clearing times confirmed by a handful of simulations placed at estimated edges.

Given where a cheaper estimate (a surrogate along the fault-on trajectory,
``sampling.cct.estimate_cct``) puts the edges of the stable clearing windows, each edge is
bracketed to ``tol`` by post-fault simulations alone (:func:`solvers.faults.clearing.clearing_outcomes`),
all edges sharing each pass's batch.  Solver-only code: the estimate enters as plain numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .clearing import (
    CLEARING_ATOL, CLEARING_RTOL, FaultOnSamples, clearing_outcomes, critical_clearing_time, windows_from,
)
from .scenario import FaultScenario
from ..region.labels import ROA_HORIZON

__all__ = ["GuidedResult", "confirm_edges"]


@dataclass
class GuidedResult:
    """Ground-truth edges confirmed by simulations placed at the estimated edges.

    Attributes
    ----------
    brackets : list of (float, float, str)
        ``(stable side, unstable side, kind)`` per confirmed edge [s], at most ``tol`` apart.
    windows : list of (float, float)
    cct : float or None
    n_simulations : int
        Post-fault runs used.
    n_fault_on_runs : int
    """

    brackets: list
    windows: list
    cct: float | None
    n_simulations: int
    n_fault_on_runs: int


def confirm_edges(scenario: FaultScenario, edges, t_max: float, stable_first: bool, stable_last: bool, *,
                  tol: float = 1e-4, horizon: float = ROA_HORIZON, rtol: float = CLEARING_RTOL,
                  atol: float = CLEARING_ATOL, max_passes: int = 40, samples: FaultOnSamples | None = None) -> GuidedResult:
    """Confirm each estimated edge by simulation: a bracket of width ``tol`` around it, walked if needed.

    ``edges`` are the estimated edges ``[(clearing time [s], "exit" | "entry"), ...]`` (an exit
    ends a stable window), ``t_max`` [s] the last clearing time considered, ``stable_first`` and
    ``stable_last`` the estimated outcomes at 0 and at ``t_max`` (where there is no edge, they
    give the windows and the CCT).

    Every edge starts with two clearing times ``tol / 2`` either side of the estimate (one batch for
    all edges).  Where both come out on the same side, the bracket steps outward by ``tol``,
    doubling the step each pass until the outcome changes, then halves back (bisection);
    all edges share each pass's batch.  With an estimate within ``tol / 2`` an edge costs two
    simulations.

    ``samples`` (:func:`solvers.faults.clearing.fault_on_samples`, e.g. the estimate's) gives the
    fault-on states; without it, or beyond it, each pass runs the fault-on system itself.
    """
    sc = scenario
    n_sim = n_fo = 0
    kw = dict(horizon=horizon, rtol=rtol, atol=atol)
    edges = list(edges)
    if not edges:
        t_end, y_end = np.array([0.0, float(t_max)]), np.array([bool(stable_first), bool(stable_last)])
        return GuidedResult([], windows_from(t_end, y_end), critical_clearing_time(t_end, y_end), 0, 0)

    def run(tc):
        nonlocal n_sim, n_fo
        tc = np.clip(np.asarray(tc, float), 0.0, None)
        n_sim += len(tc)
        n_fo += int(samples is None or not samples.covers(tc))
        return clearing_outcomes(sc, tc, samples=samples, **kw).stable

    # state per edge: known stable-side time s, unstable-side time u (None until found)
    lo = np.array([e - tol / 2 for e, _ in edges])
    hi = np.array([e + tol / 2 for e, _ in edges])
    kinds = [k for _, k in edges]
    y = run(np.concatenate([lo, hi]))
    ylo, yhi = y[: len(edges)], y[len(edges):]
    step = np.full(len(edges), tol)
    for _ in range(max_passes):
        todo = [i for i in range(len(edges)) if not (ylo[i] != yhi[i] and hi[i] - lo[i] <= tol * (1 + 1e-9))]
        if not todo:
            break
        pts, where = [], []
        for i in todo:
            if ylo[i] == yhi[i]:
                # same outcome on both sides: the edge is further out, on the side the outcome says
                exit_ = kinds[i] == "exit"
                right = ylo[i] == exit_          # exit: stable on both -> edge to the right
                pts.append(hi[i] + step[i] if right else lo[i] - step[i])
                where.append((i, "hi" if right else "lo"))
                step[i] *= 2
            else:
                pts.append(0.5 * (lo[i] + hi[i]))
                where.append((i, "mid"))
        yn = run(np.array(pts))
        for (i, w), p, v in zip(where, pts, yn):
            if w == "hi":
                lo[i], ylo[i] = hi[i], yhi[i]
                hi[i], yhi[i] = p, v
            elif w == "lo":
                hi[i], yhi[i] = lo[i], ylo[i]
                lo[i], ylo[i] = p, v
            elif v == ylo[i]:
                lo[i] = p
            else:
                hi[i] = p
    brackets = []
    for i in range(len(edges)):
        s, u = (lo[i], hi[i]) if ylo[i] else (hi[i], lo[i])
        brackets.append((float(s), float(u), "exit" if ylo[i] and not yhi[i] else "entry"))
    t_all = np.concatenate([[0.0], lo, hi, [float(t_max)]])
    y_all = np.concatenate([[bool(stable_first)], ylo, yhi, [bool(stable_last)]])
    o = np.argsort(t_all, kind="stable")
    windows = windows_from(t_all[o], y_all[o])
    return GuidedResult(brackets, windows, critical_clearing_time(t_all[o], y_all[o]), n_sim, n_fo)
