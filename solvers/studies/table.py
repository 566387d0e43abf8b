"""The table of a study (:func:`solvers.studies.run.study`): one row per operating point, written as CSV or Parquet."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..ode.tables import ColumnTable
from .design import Study

__all__ = ["StudyTable", "study_table"]


@dataclass
class StudyTable(ColumnTable):
    """The answer of a study: one row per operating point.

    Attributes
    ----------
    columns : dict of str to ndarray
        Column name to values: the varied fields, ``status`` ("ok" or "no equilibrium"), ``cct``
        [ms] (NaN where none: no equilibrium, or stable up to t_max, see ``stable_up_to_t_max``),
        ``windows`` [ms], ``n_windows``, ``n_simulations``, ``eig_max_real`` [1/s] (the post-fault
        equilibrium's slowest eigenvalue), the post-fault equilibrium angles [rad] and, where the
        study asks for it, ``stable_share`` and ``stable_share_se`` (the stable fraction of the
        point's pre-fault domain box by Monte-Carlo labels, and its standard error), and
        ``rides_through`` and ``ride_through_margin`` [-] (inf: beyond ``max_scale``) of a
        ``[ride_through]`` profile.
    units : dict of str to str
    results : list of ClearingResult or None
        Each point's full result (None without an equilibrium).
    messages : list of str
        Why a point has no equilibrium ("" otherwise).
    """

    study: Study
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    results: list = field(repr=False)
    messages: list = field(repr=False)
    seconds: float = 0.0

    def __len__(self) -> int:
        return len(self.results)

def study_table(s: Study, pts, scenarios, results, messages, seconds: float) -> StudyTable:
    """The table of ``s`` at its points ``pts``: the varied fields, then what each point's scenario (None: no
    equilibrium) and clearing result give."""
    cols: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for k, v in enumerate(s.vary):
        cols[v.field], units[v.field] = pts[:, k], v.unit
    ok = [r is not None for r in results]
    cols["status"] = np.array(["ok" if o else "no equilibrium" for o in ok], dtype=object)
    cols["cct"] = np.array([np.nan if r is None or r.cct is None else 1e3 * r.cct for r in results])
    units["cct"] = "ms"
    cols["stable_up_to_t_max"] = np.array([bool(r is not None and r.cct is None) for r in results])
    cols["windows"] = np.array([" ".join(f"{1e3 * a:.6g}-{1e3 * b:.6g}" for a, b in r.windows) if r else ""
                                for r in results], dtype=object)
    units["windows"] = "ms"
    cols["n_windows"] = np.array([len(r.windows) if r else 0 for r in results])
    cols["n_simulations"] = np.array([r.n_simulations if r else 0 for r in results])
    cols["eig_max_real"] = np.array([float(np.max(sc.post_fault.eigenvalues.real)) if sc is not None else np.nan
                                     for sc in scenarios])
    units["eig_max_real"] = "1/s"
    first = next((sc for sc in scenarios if sc is not None), None)
    if first is not None:
        for k, cv in enumerate(first.post_fault.case.converters):
            key = f"theta_{cv.name}"
            cols[key] = np.array([sc.post_fault.z0[2 * k] if sc is not None else np.nan for sc in scenarios])
            units[key] = "rad"
    return StudyTable(s, cols, units, list(results), list(messages), seconds)
