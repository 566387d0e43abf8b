"""Checking a slice's components with an oracle: is each one real, and really apart?

:func:`verify_components` labels a few interior nodes of every component of a
:class:`~surrogate.slice_report.SliceReport` (those farthest from its edge) with a labelling
callable ``label_fn(z) -> bool array`` and calls a component ``confirmed`` when the oracle puts
a majority of them in its class.  An island or a hole is also a finding about separation: the
oracle labels points on the segment to the nearest node of a rival component (another stable
one; for a hole the outer unstable set), and a component joined to its rival through the gap is
not confirmed.  The oracle may be this project's solver (:func:`solvers.labeller`), another
simulator or a measurement.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = ["verify_components"]


def _interior_cells(labels: np.ndarray, wanted: list, n_verify: int, spacing: np.ndarray) -> dict:
    """For each wanted label, the flat indices of up to ``n_verify`` nodes farthest from its edge."""
    members = np.isin(labels, wanted)
    pad = np.pad(members, 1, constant_values=False)
    dist = ndimage.distance_transform_edt(pad, sampling=spacing)[tuple(slice(1, -1) for _ in labels.shape)]
    flat_lab, flat_dist = labels.ravel(), dist.ravel()
    cand = np.flatnonzero(np.isin(flat_lab, wanted))
    order = cand[np.lexsort((cand, -flat_dist[cand], flat_lab[cand]))]  # by label, then deepest first
    labs = flat_lab[order]
    starts = np.flatnonzero(np.r_[True, labs[1:] != labs[:-1]])
    rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    keep = rank < n_verify
    out: dict = {}
    for lab, i in zip(labs[keep].tolist(), order[keep].tolist()):
        out.setdefault(int(lab), []).append(int(i))
    return out


def verify_components(comps, lab_s, lab_u, grid, label_fn, n_verify: int) -> None:
    """Label the deepest nodes of every component with ``label_fn``; set ``confirmed`` and ``separated``.

    ``comps`` are the report's components (changed in place), ``lab_s`` / ``lab_u`` the label
    grids of the stable and unstable nodes, ``grid`` the :class:`~surrogate.slices.SliceGrid`.
    """
    picks = {}
    for cls, labels in (("stable", lab_s), ("unstable", lab_u)):
        wanted = [c.label for c in comps if c.cls == cls]
        if wanted:
            cells = _interior_cells(labels, wanted, n_verify, grid.spacing)
            for c in comps:
                if c.cls == cls:
                    picks[id(c)] = cells[c.label]
    order = [idx for c in comps for idx in picks[id(c)]]
    z = grid.z[np.asarray(order, dtype=np.int64)]
    y = np.asarray(label_fn(z), dtype=bool).reshape(-1)
    at = 0
    for c in comps:
        n = len(picks[id(c)])
        got = y[at : at + n]
        c.checked_z = z[at : at + n].copy()
        at += n
        c.n_checked = n
        c.n_agree = int(got.sum()) if c.cls == "stable" else int((~got).sum())
        c.confirmed = bool(2 * c.n_agree > n)
    _check_separation(comps, lab_s, lab_u, grid, label_fn)


def _check_separation(comps, lab_s, lab_u, grid, label_fn, n_points: int = 9) -> None:
    """Label points between each confirmed island/hole and its nearest rival; set ``separated``."""
    from scipy.spatial import cKDTree

    flat_s, flat_u = lab_s.reshape(-1), lab_u.reshape(-1)
    width = np.where(grid.upper > grid.lower, grid.upper - grid.lower, 1.0)
    zs = grid.z / width
    hole_ids = {c.label for c in comps if c.role == "hole"}
    outer_u = np.nonzero((flat_u > 0) & ~np.isin(flat_u, list(hole_ids)))[0]
    stable = [c for c in comps if c.cls == "stable"]
    # the reference needs no check: the main component, else the largest stable one
    ref = next((c for c in stable if c.role == "main"), max(stable, key=lambda c: c.n_cells, default=None))
    tasks = []
    for c in comps:
        if not c.confirmed or c is ref:
            continue
        if c.cls == "stable":
            if sum(1 for o in comps if o.cls == "stable") < 2:
                continue
            mine, rivals = np.nonzero(flat_s == c.label)[0], np.nonzero((flat_s > 0) & (flat_s != c.label))[0]
        else:
            mine, rivals = np.nonzero(flat_u == c.label)[0], outer_u
        if len(mine) == 0 or len(rivals) == 0:
            continue
        d, j = cKDTree(zs[rivals]).query(zs[mine])
        i = int(np.argmin(d))
        tasks.append((c, grid.z[mine[i]], grid.z[rivals[j[i]]]))
    if not tasks:
        return
    t = np.linspace(0.0, 1.0, n_points + 2)[1:-1, None]
    z = np.vstack([a + t * (b - a) for _, a, b in tasks])
    y = np.asarray(label_fn(z), dtype=bool).reshape(len(tasks), n_points)
    for (c, _, _), got in zip(tasks, y):
        same = got if c.cls == "stable" else ~got
        c.separated = not bool(same.all())
        if not c.separated:
            c.confirmed = False
