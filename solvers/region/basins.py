"""Basin stability: the share of each attractor's basin among sampled states, and its curves over a parameter.

The basin stability of attractor A under a sampling distribution is the probability that a state
drawn from it reaches A (Menck et al., Nature Physics 2013).  From ``n`` labelled points it is the
share ``p = n_A / n``, with the binomial standard error ``sqrt(p (1 - p) / n)``: the figures pybasin
and bSTAB report.  Undecided runs are their own row, in ``n``, so the shares add to 1.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..ode.tables import ColumnTable
from .attractors import AttractorLabels, attractor_labels

__all__ = ["BasinStability", "basin_stability", "BasinStudy", "basin_stability_study"]


@dataclass
class BasinStability(ColumnTable):
    """One row per attractor (and ``undecided`` where some runs decided none).

    Attributes
    ----------
    columns : dict of str to ndarray
        ``attractor`` (name), ``kind``, ``period`` [s] (NaN where none), ``count``, ``share`` [-]
        and ``standard_error`` [-].
    units : dict of str to str
    n : int
        The labelled points.
    """

    columns: dict
    units: dict
    n: int

    def share(self, name: str) -> float:
        """The basin stability of the attractor ``name`` (0 for a name no run reached)."""
        return self._of(name, "share")

    def standard_error(self, name: str) -> float:
        """Its standard error (0 for a name no run reached)."""
        return self._of(name, "standard_error")

    def _of(self, name: str, column: str) -> float:
        hit = self.columns["attractor"] == name
        return float(self.columns[column][hit][0]) if hit.any() else 0.0

    def __str__(self) -> str:
        lines = [f"{'attractor':16} {'kind':18} {'period [s]':>10} {'count':>7} {'share':>8} {'std. error':>10}"]
        for i in range(len(self)):
            c = {k: v[i] for k, v in self.columns.items()}
            period = "" if not math.isfinite(c["period"]) else f"{c['period']:.4g}"
            lines.append(f"{c['attractor']:16} {c['kind']:18} {period:>10} {c['count']:7d} {c['share']:8.4f} "
                         f"{c['standard_error']:10.4f}")
        return "\n".join(lines)


def basin_stability(labels, attractors=None) -> BasinStability:
    """The share of each attractor's basin among labelled points, with binomial standard errors.

    Parameters
    ----------
    labels : AttractorLabels or array_like of str
        The solver's labels, or each point's attractor by name (``"undecided"`` where none), as a
        basin surrogate's verified answers give them.
    attractors : mapping of str to (str, float), optional
        With names: each attractor's ``(kind, period [s])``, in the order of the rows (attractors
        no point reached keep a row with count 0; names not listed follow, of kind ``"-"``).
    """
    if isinstance(labels, AttractorLabels):
        counts, n = labels.counts(), len(labels)
        kinds = {a.name: (a.kind, a.period) for a in labels.attractors}
    else:
        names = np.asarray(labels, dtype=object).reshape(-1)
        kinds = {str(k): (str(v[0]), float(v[1])) for k, v in dict(attractors or {}).items()}
        seen, first = np.unique(names.astype(str), return_index=True)
        order = [k for k in kinds if k != "undecided"] + [str(v) for v in seen[np.argsort(first)]
                                                           if v not in kinds and v != "undecided"]
        counts = {k: int(np.sum(names == k)) for k in order}
        if np.any(names == "undecided"):
            counts["undecided"] = int(np.sum(names == "undecided"))
        n = names.size
    if n == 0:
        raise ValueError("basin stability needs at least one labelled point")
    names = list(counts)
    p = np.array([counts[k] / n for k in names])
    columns = {"attractor": np.array(names, dtype=object),
               "kind": np.array([kinds.get(k, ("undecided" if k == "undecided" else "-",))[0] for k in names],
                                dtype=object),
               "period": np.array([kinds.get(k, (None, float("nan")))[1] for k in names], dtype=np.float64),
               "count": np.array([counts[k] for k in names], dtype=np.int64),
               "share": p, "standard_error": np.sqrt(p * (1 - p) / n)}
    return BasinStability(columns=columns, units={"period": "s"}, n=n)


@dataclass
class BasinStudy(ColumnTable):
    """Basin stability over a parameter: one row per value, a share and a standard error column per attractor.

    Attributes
    ----------
    columns : dict of str to ndarray
        ``parameter``, then ``share <name>`` and ``standard_error <name>`` for every attractor name
        met at any value (0 where no run reached it there).
    units : dict of str to str
    labels : list of AttractorLabels
        Each value's labels.
    """

    columns: dict
    units: dict
    labels: list = field(repr=False)

    def shares(self, name: str) -> np.ndarray:
        """The curve of attractor ``name``'s basin stability over the parameter."""
        return self.columns[f"share {name}"]


def basin_stability_study(system_at: Callable[[float], object], values: Sequence[float], z, *,
                          parameter: str = "parameter", unit: str = "", **options) -> BasinStudy:
    """Basin stability at each value of a parameter: the shares as curves (pybasin's and bSTAB's studies).

    Parameters
    ----------
    system_at : callable
        ``system_at(value) -> ODESystem``.
    values : sequence of float
        The parameter's values.
    z : array_like, shape (n, dim)
        The points labelled at every value (one sample of the distribution, so that the curves'
        differences are the parameter's, not the draws').
    parameter, unit : str
        The parameter's name and unit, for the table.
    **options
        :func:`~solvers.region.attractors.attractor_labels`' options (``horizon`` and ``transient``
        at least; ``known`` names the attractors alike at every value).
    """
    vals = np.asarray(values, dtype=np.float64).reshape(-1)
    if vals.size == 0 or not np.all(np.isfinite(vals)):
        raise ValueError(f"values must be a non-empty sequence of finite numbers, got {values!r}")
    tables, labels = [], []
    for v in vals:
        lab = attractor_labels(system_at(float(v)), z, **options)
        labels.append(lab)
        tables.append(basin_stability(lab))
    names = list(dict.fromkeys(k for t in tables for k in t.columns["attractor"]))
    columns = {parameter: vals}
    for k in names:
        columns[f"share {k}"] = np.array([t.share(k) for t in tables])
        columns[f"standard_error {k}"] = np.array([t.standard_error(k) for t in tables])
    return BasinStudy(columns=columns, units={parameter: unit} if unit else {}, labels=labels)
