"""The learner's oracle: solver labels of the points it asks for, read back from a store where it holds them."""

from __future__ import annotations

from collections import Counter

import numpy as np
import torch

from solvers import label_details
from solvers.ode.status import numerical

__all__ = ["Oracle", "progress_bar"]


def progress_bar(enabled: bool, total: int, desc: str, unit: str = "pt"):
    """A tqdm bar of ``total`` ``unit`` (none shown unless ``enabled``)."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, unit=unit, dynamic_ncols=True)


class Oracle:
    """The labels an :class:`~sampling.learner.ActiveLearner` asks for: the system's, with its label kind,
    horizon, initial region, executor and options.

    With a store, points it already holds are read back and each new batch is appended as it
    finishes, tagged with its source and :attr:`round`.  It counts the forward runs' outcomes
    and the labels not decided since :meth:`take_counts` last took them.

    Parameters
    ----------
    system : ODESystem
    kind : str
    label_horizon : float
        The horizon the labels answer [s].
    ellipsoid : Ellipsoid
    executor, store : optional
        Where the batches run; the labelled-data store.
    along : tuple of float
        Times [s] at which runs' passed states are labelled too, where a call asks for them.
    label_options : dict
        Further options of :func:`solvers.label_details`.
    progress : bool
        Show a bar by default.
    """

    def __init__(self, system, kind: str, label_horizon: float, ellipsoid, *, executor=None, store=None,
                 along=(), label_options: dict | None = None, progress: bool = False) -> None:
        self.system, self.kind, self.label_horizon, self.ellipsoid = system, kind, float(label_horizon), ellipsoid
        self.executor, self.store, self.along = executor, store, tuple(along)
        self.label_options = dict(label_options or {})
        self.progress = bool(progress)
        self.round = 0  # the round new rows are stored under
        self.undecided = 0  # labels not decided since the last take_counts (runs that ended numerically)
        self.outcomes = Counter()  # the forward runs' outcomes since the last take_counts, by name

    def take_counts(self) -> tuple[int, Counter]:
        """The undecided labels and the outcomes counted since the last call; the counts start again."""
        out = (self.undecided, self.outcomes)
        self.undecided, self.outcomes = 0, Counter()
        return out

    def __call__(self, z: np.ndarray, desc: str = "labelling", show: bool | None = None,
                 source: str = "acquired", along: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, tuple | None, np.ndarray]:
        """Solver labels and times-to-region under a progress bar (counting labels).

        With a store, points it already holds are read back and each new batch is appended
        as it finishes (tagged with ``source`` and the current round).  With ``along`` (and
        the oracle's ``along`` times) also ``(z, y)`` of the in-domain states the runs
        passed, else None; the store does not keep which run passed a state, so there every
        point is run again and only what it lacks is appended.  Last, whether each label is
        decided (:attr:`solvers.LabelResult.decided`): a run that ended for a numerical reason
        is no evidence, and no caller trains on it.
        """
        times = self.along if along else ()
        n = len(z)
        y = np.zeros(n, dtype=bool)
        s = np.full(n, np.inf)
        decided = np.ones(n, dtype=bool)
        todo = np.arange(n)
        known = np.zeros(n, bool)
        st = self.store
        if st is not None and n:
            found, rows = st.lookup(z, kind=self.kind, horizon=self.label_horizon)
            if found.any():
                old = st.read()
                y[found], s[found] = old.label[rows[found]], old.time_to_region[rows[found]]
                decided[found] = ~numerical(old.status[rows[found]])
                known = found
                if not times:
                    todo = np.nonzero(~found)[0]

        def keep(lo, hi, r):
            if st is None:
                return
            rows_ = todo[lo:hi]
            new = ~known[rows_]
            if new.any():
                st.append(z[rows_][new], r.labels[new], kind=self.kind, horizon=r.horizon, source=source,
                          round=self.round, time_to_region=r.time_to_region[new], status=r.status[new],
                          outcome=r.outcome[new])
            a = self.in_domain(r.along)
            if a is not None and len(a[1]):
                fresh = ~st.lookup(a[0], kind=self.kind, horizon=r.horizon)[0]
                st.append(a[0][fresh], a[1][fresh], kind=self.kind, horizon=r.horizon, source="along",
                          round=self.round, time_to_region=a[2][fresh])

        r = None
        with progress_bar(self.progress if show is None else show, n, desc) as bar:
            bar.update(n - len(todo))
            if len(todo):
                r = label_details(self.system, z[todo], self.label_horizon, self.kind, ellipsoid=self.ellipsoid,
                                  executor=self.executor, batch_size=None if self.executor is not None else 5000,
                                  progress=bar.update, on_batch=keep, along=times or None, **self.label_options)
                y[todo], s[todo], decided[todo] = r.labels, r.time_to_region, r.decided
                self.outcomes.update(r.outcome_counts())
        self.undecided += int((~decided).sum())
        if not times:
            return y, s, None, decided
        if r is None:  # no points
            return y, s, (np.zeros((0, self.system.dim)), np.zeros(0, bool)), decided
        # the whole call's states, in the order of the points whatever order the batches finished in
        a = self.in_domain(r.along)
        return y, s, (a[0], a[1]), decided

    def in_domain(self, along):
        """``(z, y, time_to_region)`` of the passed states inside the domain (None for None)."""
        if along is None:
            return None
        inside = self.system.in_domain(torch.as_tensor(along.z)).numpy() if len(along.z) else np.zeros(0, bool)
        return along.z[inside], along.labels[inside], along.time_to_region[inside]
