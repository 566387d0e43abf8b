"""Checking a slice's components with an oracle: is each one real, and really apart?

:func:`verify_components` labels a few interior nodes of every component of a
:class:`~surrogate.slice_report.SliceReport` (those farthest from its edge) with a labelling
callable ``label_fn(z) -> bool array`` and calls a component ``confirmed`` when the oracle puts
a majority of them in its class *and* it is found apart from its rival.

An island or a hole is a finding about separation, and a straight segment to the nearest rival
proves nothing: the set may reach the rival through a curved filament thinner than the grid.
So the separation check follows the set itself (:func:`_separation`).  Around each island (or
hole) and the part of its rival nearest to it (another stable component; for a hole the outer
unstable set), a box of the slice grid is refined ``r`` times for each factor ``r`` of
``refine`` (default 2 and 4), every in-domain node of the finer grid is labelled by the oracle
(one ``label_fn`` call per refinement level, for all components together), and the
oracle's set is split into components at *full* connectivity, so that diagonal steps count:

- ``"joined"``: at every level a component of the oracle's set holds both nodes of the
  component and nodes of its rival (a path at the finer resolution);
- ``"separated"``: at every level no component holding the component's nodes reaches its rival
  nor the border of the box (where the box is not the edge of the slice), so no path exists at
  that resolution; ``separation_h`` is the finest node spacing checked [slice units];
- ``"undecided"``: the levels disagree, a component reaches the border of its box (a path might
  leave it), or the refined boxes exceed ``max_points`` oracle labels per level.

Fine nodes in cells more than two coarse nodes deep inside the component or its rival are not
labelled: they keep the surrogate's class there (its deepest nodes are the ones the oracle
checked first), so the labels go to the band around both and the gap between them.

The main component, or without one the largest stable one, is the reference and is not checked
for separation.  The oracle may be this project's solver (:func:`solvers.labeller`), another
simulator or a measurement.
"""

from __future__ import annotations

import numpy as np

__all__ = ["verify_components", "SEPARATIONS"]

#: Outcomes of the separation check (:attr:`surrogate.Component.separation`).
SEPARATIONS = ("joined", "separated", "undecided")
_REL_TOL = 1e-9  # of the box width, as in surrogate.slices


def _interior_cells(labels: np.ndarray, wanted: list, n_verify: int, spacing: np.ndarray) -> dict:
    """For each wanted label, the flat indices of up to ``n_verify`` nodes farthest from its edge."""
    from scipy import ndimage  # here: scipy's import stays off every command's start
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


def verify_components(comps, lab_s, lab_u, grid, label_fn, n_verify: int, refine=(2, 4),
                      max_points: int = 100_000) -> None:
    """Label the deepest nodes of every component with ``label_fn``; set ``confirmed`` and ``separation``.

    ``comps`` are the report's components (changed in place), ``lab_s`` / ``lab_u`` the label
    grids of the stable and unstable nodes, ``grid`` the :class:`~surrogate.slices.SliceGrid`;
    ``refine`` the refinement factors of the separation check and ``max_points`` its budget of
    oracle labels per level (see the module docstring).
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
    _separation(comps, lab_s, lab_u, grid, label_fn, refine, max_points)


# ---------------------------------------------------------------------- separation by refinement
def _tasks(comps, lab_s, lab_u, grid):
    """``(component, mine, rivals)`` flat-index arrays for every confirmed island and hole to check."""
    flat_s, flat_u = lab_s.reshape(-1), lab_u.reshape(-1)
    hole_ids = [c.label for c in comps if c.role == "hole"]
    outer_u = np.flatnonzero((flat_u > 0) & ~np.isin(flat_u, hole_ids))
    stable = [c for c in comps if c.cls == "stable"]
    # the reference needs no check: the main component, else the largest stable one
    ref = next((c for c in stable if c.role == "main"), max(stable, key=lambda c: c.n_cells, default=None))
    out = []
    for c in comps:
        if not c.confirmed or c is ref:
            continue
        if c.cls == "stable":
            if len(stable) < 2:
                continue
            mine, rivals = np.flatnonzero(flat_s == c.label), np.flatnonzero((flat_s > 0) & (flat_s != c.label))
        else:
            mine, rivals = np.flatnonzero(flat_u == c.label), outer_u
        if len(mine):
            out.append((c, mine, rivals))
    return out


def _box(grid, mine, rivals, pad: int, hole: bool, max_nodes: int):
    """Index box (lo, hi inclusive) around ``mine``, a quarter (a tenth for a hole) and at least ``pad`` nodes wider.

    For an island it also takes in the rival node nearest to it, so that a path to the rival can
    be seen, when that box holds at most ``max_nodes`` fine nodes; a hole, or an island whose
    box would be enclosed in its own, is proven apart by its own surroundings alone.
    """
    from scipy.spatial import cKDTree

    shape = np.array(grid.shape)
    im = np.array(np.unravel_index(mine, grid.shape)).T

    def around(p):
        lo, hi = p.min(0), p.max(0)
        frac = 0.1 if hole else 0.25  # room for the oracle's set to differ from the surrogate's
        grow = np.maximum(pad, np.ceil(frac * (hi - lo)).astype(int))
        return np.maximum(lo - grow, 0), np.minimum(hi + grow, shape - 1)

    own = around(im)
    if len(rivals) and not hole:
        ir = np.array(np.unravel_index(rivals, grid.shape)).T
        d, j = cKDTree(ir * grid.spacing).query(im * grid.spacing)
        both = around(np.vstack([im, ir[j[np.argmin(d)]][None, :]]))
        if np.prod(both[1] - both[0] + 1) <= max_nodes:
            return both
    return own


def _fine_nodes(grid, lo, hi, r: int):
    """Nodes of the box refined ``r`` times: shape, z (clipped), in-domain mask, global-border mask."""
    k = grid.ndim
    shape = tuple(int((hi[j] - lo[j]) * r + 1) for j in range(k))
    axes = [grid.axes[j][lo[j]] + np.arange(shape[j]) * (grid.spacing[j] / r) for j in range(k)]
    mesh = np.meshgrid(*axes, indexing="ij")
    z = grid.lift(np.stack([m.ravel() for m in mesh], axis=1))
    width = grid.upper - grid.lower
    tol = _REL_TOL * np.where(width > 0, width, 1.0)
    inside = np.all((z >= grid.lower - tol) & (z <= grid.upper + tol), axis=1)
    z[inside] = np.clip(z[inside], grid.lower, grid.upper)
    border = np.zeros(shape, dtype=bool)  # fine nodes on the border of the whole grid
    for j in range(k):
        idx = [slice(None)] * k
        if lo[j] == 0:
            idx[j] = 0
            border[tuple(idx)] = True
        if hi[j] == grid.shape[j] - 1:
            idx[j] = -1
            border[tuple(idx)] = True
    return shape, z, inside.reshape(shape), border


def _deep(flat, grid, lo, hi, r: int, shape, depth: int) -> np.ndarray:
    """Fine nodes of the box inside cells whose corners all lie ``depth`` nodes deep in the set ``flat``."""
    from scipy import ndimage  # here: scipy's import stays off every command's start
    k = grid.ndim
    m = np.zeros(grid.shape, dtype=bool)
    m.reshape(-1)[flat] = True
    m = ndimage.binary_erosion(m, ndimage.generate_binary_structure(k, k), iterations=depth, border_value=1)
    m = m[tuple(slice(lo[j], hi[j] + 1) for j in range(k))]
    out = np.ones(shape, dtype=bool)
    f = np.indices(shape)
    for corner in range(2**k):
        idx = tuple(np.minimum((f[j] // r) + ((corner >> j) & 1) * (f[j] % r > 0), m.shape[j] - 1) for j in range(k))
        out &= m[idx]
    return out


def _decide(c, mine, rivals, grid, lo, hi, r, shape, inside, border, skip, y) -> str:
    """One level's verdict for one component: "joined", "separated" or "open" (reaches the box border)."""
    from scipy import ndimage  # here: scipy's import stays off every command's start
    k = grid.ndim
    lab = np.zeros(shape, dtype=bool)
    lab[inside & ~skip] = y
    lab[skip] = c.cls == "stable"  # deep nodes (not labelled) belong to their set
    if c.cls == "stable":
        member = lab & inside
        rival = np.zeros(shape, dtype=bool)
    else:  # a hole joins the outside: out-of-domain nodes and the border of the whole grid are rivals
        member = ~lab | ~inside
        rival = ~inside | border
    def local(flat):
        g = np.array(np.unravel_index(flat, grid.shape)).T
        g = g[np.all((g >= lo) & (g <= hi), axis=1)]
        return tuple(((g - lo) * r).T)
    rival[local(rivals)] = True
    rival &= member
    seeds = np.zeros(shape, dtype=bool)
    seeds[local(mine)] = True
    seeds &= member
    comp, _ = ndimage.label(member, structure=ndimage.generate_binary_structure(k, k))
    ids = np.unique(comp[seeds])
    ids = ids[ids > 0]
    if len(ids) == 0:
        return "open"  # the oracle put none of the component's own nodes in its class here
    reach = np.isin(comp, ids)
    if (reach & rival).any():
        return "joined"
    edge = np.zeros(shape, dtype=bool)  # box faces that are not the border of the whole grid
    for j in range(k):
        idx = [slice(None)] * k
        if lo[j] > 0:
            idx[j] = 0
            edge[tuple(idx)] = True
        if hi[j] < grid.shape[j] - 1:
            idx[j] = -1
            edge[tuple(idx)] = True
    return "open" if (reach & edge & inside).any() else "separated"


def _separation(comps, lab_s, lab_u, grid, label_fn, refine, max_points: int, pad: int = 3, depth: int = 2) -> None:
    """Refine a box around each island/hole and its rival, label it, look for a path; set ``separation``."""
    tasks = _tasks(comps, lab_s, lab_u, grid)
    if not tasks:
        return
    verdicts: dict = {id(c): [] for c, _, _ in tasks}
    rmax = max(refine)
    cap = max(1, max_points // rmax ** grid.ndim // 2)  # coarse nodes of a box that may take in its rival
    boxes = {id(c): _box(grid, mine, rivals, pad, c.cls != "stable", cap) for c, mine, rivals in tasks}
    h = {}
    for r in refine:
        batch, used = [], 0
        for c, mine, rivals in tasks:
            lo, hi = boxes[id(c)]
            shape, z, inside, border = _fine_nodes(grid, lo, hi, int(r))
            skip = _deep(mine, grid, lo, hi, int(r), shape, depth)
            if len(rivals):
                skip |= _deep(rivals, grid, lo, hi, int(r), shape, depth)
            ask = inside & ~skip
            n = int(ask.sum())
            if used + n > max_points:
                verdicts[id(c)].append("budget")
                continue
            used += n
            batch.append((c, mine, rivals, lo, hi, shape, z[ask.ravel()], inside, border, skip))
        if not batch:
            continue
        y = np.asarray(label_fn(np.vstack([b[6] for b in batch])), dtype=bool).reshape(-1)
        at = 0
        for c, mine, rivals, lo, hi, shape, z, inside, border, skip in batch:
            got = y[at : at + len(z)]
            at += len(z)
            verdicts[id(c)].append(_decide(c, mine, rivals, grid, lo, hi, int(r), shape, inside, border, skip, got))
            h[id(c)] = min(h.get(id(c), np.inf), float(np.max(grid.spacing) / r))
    for c, _, _ in tasks:
        v = set(verdicts[id(c)])
        c.separation = v.pop() if len(v) == 1 and v <= {"joined", "separated"} else "undecided"
        c.separation_h = h.get(id(c)) if c.separation == "separated" else None
        if c.separation != "separated":
            c.confirmed = False
