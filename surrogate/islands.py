"""Islands and holes of a learned stable set on a slice, checked with the solver.

A region of attraction is connected, but a time-limited one, or a surrogate's picture of either,
can show *islands* (stable parts cut off from the rest) and *holes* (unstable parts enclosed by
stable ones); projections hide both, cross-sections show them (paper Sec. III-B, Fig. 6 and 7).
:func:`find_islands` grids a hyperplane ``normal . z = intercept`` of the domain box
(:func:`surrogate.slices.slice_grid`), labels every node with the surrogate's decision
(``model.predict``, i.e. its threshold), and splits the stable and the unstable nodes into
connected components (``scipy.ndimage.label``, any slice dimension).

- Every stable component is reported.  The one that holds the projection of the equilibrium
  onto the slice is the *main* component; every other one is an *island* (so a slice that
  misses the stable set around the equilibrium reports only islands).
- An unstable component is a *hole* when it touches no edge of the slice, i.e. no masked node
  (outside the domain box) and no border of the grid.

With ``verify=True`` a few interior nodes of every reported component (those farthest from the
component's edge) are labelled by forward simulation (:func:`solvers.label`, with the model's
label kind and horizon); a component is ``confirmed`` when the solver agrees with its class on a
majority of them, so a surrogate artefact is not reported as a finding.  An island or a hole is
a finding about *separation* too: where several stable components are reported, the solver also
labels points on the segment from each island to the nearest node of another stable component
(from each hole to the nearest node of the outer unstable set); the main component, or without
one the largest stable component, is the reference and is not checked.  If every one of them is in the
component's class, the two are joined through the gap (a thin tongue below the grid resolution,
or a surrogate that cut a region in two): ``separated`` is False and the component is not
confirmed.

Connectivity: ``"face"`` joins nodes that share a face (``ndimage.generate_binary_structure(k,
1)``), ``"full"`` also diagonal neighbours (``(k, k)``).  The stable set uses the chosen one and
the unstable set the other, the dual pair of digital topology: with the same connectivity for
both, a stable ring that is closed only through diagonal steps would have a hole that leaks out
through the same diagonal, and the counts would contradict each other.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from .slices import SliceGrid, plane_grid_2d, slice_grid

__all__ = ["Component", "SliceReport", "find_islands", "find_islands_2d", "CONNECTIVITIES"]

CONNECTIVITIES = ("face", "full")
_LABEL_KINDS = ("tlroa", "roa")


@dataclass
class Component:
    """One connected component of the stable or the unstable nodes of a slice.

    Attributes
    ----------
    label : int
        Its value in :attr:`SliceReport.stable_labels` or :attr:`SliceReport.unstable_labels`.
    cls : {"stable", "unstable"}
        The surrogate's class on it.
    role : {"main", "island", "hole"}
        ``main``: the stable component holding the equilibrium's projection; ``island``: any
        other stable component; ``hole``: an unstable component touching no edge of the slice.
    n_cells : int
        Number of grid nodes.
    volume : float
        ``n_cells * cell_volume`` [slice units ** k].
    centroid : numpy.ndarray, shape (d,)
        Mean of its nodes [coordinate units].
    bbox_lower, bbox_upper : numpy.ndarray, shape (d,)
        Bounding box of its nodes [coordinate units].
    mean_uncertainty : float
        Mean of ``model.uncertainty`` over its nodes (NaN if the model has none).
    touches_edge : bool
        Whether it touches a masked node or the grid border.
    n_checked, n_agree : int
        Nodes labelled by the solver, and how many of those the solver put in the component's
        class (0 when not verified).
    confirmed : bool or None
        ``n_agree > n_checked / 2`` and not found joined to another component (``separated`` not
        False); None when not verified.
    separated : bool or None
        For an island or a hole: False when the solver put every point of the segment to the
        nearest other component of its class in that class (joined through the gap), True when
        at least one lies in the other class; None when not checked (the reference component:
        the main one, else the largest stable one; no verification).
    checked_z : numpy.ndarray, shape (n_checked, d)
        The nodes that were labelled [coordinate units].
    """

    label: int
    cls: str
    role: str
    n_cells: int
    volume: float
    centroid: np.ndarray
    bbox_lower: np.ndarray
    bbox_upper: np.ndarray
    mean_uncertainty: float
    touches_edge: bool
    n_checked: int = 0
    n_agree: int = 0
    confirmed: bool | None = None
    checked_z: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    separated: bool | None = None

    def to_dict(self) -> dict:
        """JSON-able dict (arrays as lists, NaN as None)."""
        return {
            "label": int(self.label),
            "class": self.cls,
            "role": self.role,
            "n_cells": int(self.n_cells),
            "volume": float(self.volume),
            "centroid": self.centroid.tolist(),
            "bbox_lower": self.bbox_lower.tolist(),
            "bbox_upper": self.bbox_upper.tolist(),
            "mean_uncertainty": None if not np.isfinite(self.mean_uncertainty) else float(self.mean_uncertainty),
            "touches_edge": bool(self.touches_edge),
            "n_checked": int(self.n_checked),
            "n_agree": int(self.n_agree),
            "confirmed": self.confirmed,
            "separated": self.separated,
            "checked_z": np.asarray(self.checked_z).tolist(),
        }


@dataclass
class SliceReport:
    """The surrogate's stable set on a slice, split into components.

    Attributes
    ----------
    grid : SliceGrid
        The slice and its nodes.
    stable : numpy.ndarray of bool, shape ``grid.shape``
        The surrogate's decision (False outside the domain box).
    proba : numpy.ndarray, shape ``grid.shape``
        P(stable) (NaN outside the domain box).
    uncertainty : numpy.ndarray, shape ``grid.shape``
        ``model.uncertainty`` (NaN outside the box or when the model has none).
    stable_labels, unstable_labels : numpy.ndarray of int, shape ``grid.shape``
        Component labels of the stable and of the unstable in-domain nodes (0: not in the set).
    components : list of Component
        All stable components (largest first, the main one leading), then the holes.
    n_unstable_components : int
        All unstable components, holes or not.
    connectivity : str
        Of the stable set (the unstable set uses the other one).
    threshold : float or None
        The model's decision threshold when it exposes one.
    equilibrium : numpy.ndarray or None
        The equilibrium [coordinate units], when known.
    equilibrium_projection : numpy.ndarray or None
        Its orthogonal projection onto the slice [coordinate units].
    equilibrium_distance : float or None
        Distance of the equilibrium from the slice [coordinate units].
    verified : bool
        Whether the components were checked with the solver.
    kind : str or None
        Label kind of the solver check (``"tlroa"`` or ``"roa"``).
    horizon : float or None
        Horizon of the solver check [s].
    fingerprint : str or None
        Fingerprint of the system used for the check (else the model's).
    names, units : tuple of str
        Coordinate names and units.
    """

    grid: SliceGrid
    stable: np.ndarray
    proba: np.ndarray
    uncertainty: np.ndarray
    stable_labels: np.ndarray
    unstable_labels: np.ndarray
    components: list
    n_unstable_components: int
    connectivity: str
    threshold: float | None
    equilibrium: np.ndarray | None
    equilibrium_projection: np.ndarray | None
    equilibrium_distance: float | None
    verified: bool
    kind: str | None
    horizon: float | None
    fingerprint: str | None
    names: tuple
    units: tuple

    # ------------------------------------------------------------------ views
    @property
    def stable_components(self) -> list:
        """The stable components (main and islands)."""
        return [c for c in self.components if c.cls == "stable"]

    @property
    def main(self) -> Component | None:
        """The main component, or None when no stable component holds the equilibrium's projection."""
        return next((c for c in self.components if c.role == "main"), None)

    @property
    def islands(self) -> list:
        """Stable components other than the main one."""
        return [c for c in self.components if c.role == "island"]

    @property
    def holes(self) -> list:
        """Unstable components that touch no edge of the slice."""
        return [c for c in self.components if c.role == "hole"]

    @property
    def n_stable_components(self) -> int:
        return len(self.stable_components)

    @property
    def n_islands(self) -> int:
        return len(self.islands)

    @property
    def n_holes(self) -> int:
        return len(self.holes)

    @property
    def all_confirmed(self) -> bool | None:
        """True when the solver confirmed every reported component; None when not verified."""
        if not self.verified:
            return None
        return all(bool(c.confirmed) for c in self.components)

    # ------------------------------------------------------------------ output
    def _plane(self) -> str:
        g = self.grid
        if g.normal is not None:
            nv = ", ".join(f"{v:g}" for v in g.normal)
            return f"hyperplane [{nv}] . z = {g.intercept:g}"
        dirs = "; ".join("[" + ", ".join(f"{v:.3g}" for v in b) + "]" for b in g.basis)
        return f"plane through [{', '.join(f'{v:.4g}' for v in g.point)}] along {dirs}"

    def table(self, max_rows: int = 30) -> str:
        """A readable table of the components, with a header and a summary line.

        Parameters
        ----------
        max_rows : int
            At most this many component rows (the largest stable ones and all holes first).
        """
        g = self.grid
        lines = [
            f"slice: {self._plane()}",
            f"grid: {' x '.join(map(str, g.shape))} nodes, {g.n_in_domain} in the domain box, "
            f"cell volume {g.cell_volume:.4g}, connectivity {self.connectivity}, "
            f"threshold {'n/a' if self.threshold is None else f'{self.threshold:.4g}'}",
        ]
        if self.equilibrium_projection is None:
            lines.append("equilibrium: unknown (no main component)")
        else:
            where = "in the main component" if self.main is not None else "in no stable component"
            lines.append(
                f"equilibrium projection ({self.equilibrium_distance:.4g} from the slice): {where}"
            )
        scale = np.maximum(np.abs(g.lower), np.abs(g.upper))

        def num(v, i):  # rounding noise of a symmetric slice prints as 0
            return f"{0.0 if abs(v) < 1e-12 * max(scale[i], 1.0) else v:.4g}"

        head = f"{'#':>3}  {'role':6}  {'class':8}  {'cells':>8}  {'volume':>10}  {'mean unc.':>9}  {'solver':>7}  {'confirmed':9}  centroid"
        lines += [head, "-" * len(head)]
        for n, c in enumerate(self.components[:max_rows]):
            solver = f"{c.n_agree}/{c.n_checked}" if c.confirmed is not None else "-"
            conf = "-" if c.confirmed is None else ("yes" if c.confirmed else ("NO joined" if c.separated is False else "NO"))
            unc = "n/a" if not np.isfinite(c.mean_uncertainty) else f"{c.mean_uncertainty:.3g}"
            cen = ", ".join(f"{nm}={num(v, i)}" for i, (nm, v) in enumerate(zip(self.names, c.centroid)))
            lines.append(
                f"{n + 1:>3}  {c.role:6}  {c.cls:8}  {c.n_cells:>8d}  {c.volume:>10.4g}  {unc:>9}  {solver:>7}  {conf:9}  {cen}"
            )
            box = ", ".join(
                f"{nm} in [{num(lo, i)}, {num(hi, i)}]"
                for i, (nm, lo, hi) in enumerate(zip(self.names, c.bbox_lower, c.bbox_upper))
            )
            lines.append(f"{'':>5}box: {box}")
        if len(self.components) > max_rows:
            lines.append(f"... and {len(self.components) - max_rows} more components")
        summary = (
            f"summary: {self.n_stable_components} stable component(s), {self.n_islands} island(s), "
            f"{self.n_holes} hole(s)"
        )
        if self.verified:
            bad = [str(i + 1) for i, c in enumerate(self.components) if not c.confirmed]
            h = "default horizon" if self.horizon is None else f"horizon {self.horizon:g} s"
            summary += (
                f"; solver ({self.kind}, {h}): "
                + ("all confirmed" if not bad else f"NOT confirmed: #{', #'.join(bad)}")
            )
        else:
            summary += "; not checked with the solver"
        lines.append(summary)
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-able summary: the slice, the counts and every component (no per-node arrays)."""
        g = self.grid

        def vec(a):
            return None if a is None else np.asarray(a, dtype=float).tolist()

        d = {
            "slice": {
                "normal": vec(g.normal),
                "intercept": g.intercept,
                "basis": g.basis.tolist(),
                "point": g.point.tolist(),
                "shape": list(g.shape),
                "n_in_domain": g.n_in_domain,
                "cell_volume": g.cell_volume,
                "lower": g.lower.tolist(),
                "upper": g.upper.tolist(),
            },
            "names": list(self.names),
            "units": list(self.units),
            "connectivity": self.connectivity,
            "threshold": self.threshold,
            "equilibrium": vec(self.equilibrium),
            "equilibrium_projection": vec(self.equilibrium_projection),
            "equilibrium_distance": self.equilibrium_distance,
            "n_stable_components": self.n_stable_components,
            "n_islands": self.n_islands,
            "n_holes": self.n_holes,
            "n_unstable_components": self.n_unstable_components,
            "verified": self.verified,
            "all_confirmed": self.all_confirmed,
            "kind": self.kind,
            "horizon": self.horizon,
            "fingerprint": self.fingerprint,
            "components": [c.to_dict() for c in self.components],
        }
        json.dumps(d)  # fail here, not in the caller's writer
        return d


# ---------------------------------------------------------------------- resolution of inputs
def _model_system(model, system):
    if system is not None:
        return system
    return getattr(model, "system", None)


def _model_fingerprint(model) -> str | None:
    fp = getattr(model, "fingerprint_", None)
    if fp is None:
        fp = ((getattr(model, "metadata_", None) or {}).get("system") or {}).get("fingerprint")
    return fp


def _equilibrium(model, system, equilibrium, dim: int) -> np.ndarray | None:
    if equilibrium is not None:
        z0 = np.asarray(equilibrium, dtype=np.float64).reshape(-1)
    elif system is not None and getattr(system, "z0", None) is not None:
        z0 = np.asarray(system.z0, dtype=np.float64).reshape(-1)
    else:
        desc = (((getattr(model, "metadata_", None) or {}).get("system") or {}).get("describe") or {})
        if desc.get("equilibrium") is None:
            return None
        z0 = np.asarray(desc["equilibrium"], dtype=np.float64).reshape(-1)
    if z0.size != dim or not np.all(np.isfinite(z0)):
        raise ValueError(f"equilibrium must be {dim} finite numbers, got {z0.tolist()}")
    return z0


def _label_setting(model, kind, horizon) -> tuple[str, float | None]:
    meta = getattr(model, "metadata_", None) or {}
    k = kind if kind is not None else meta.get("kind", getattr(model, "kind", None))
    h = horizon if horizon is not None else meta.get("horizon", getattr(model, "horizon", None))
    if k not in _LABEL_KINDS:
        if kind is not None:
            raise ValueError(f"kind must be one of {_LABEL_KINDS}, got {kind!r}")
        # a model labelled some other way ("forward", None): within its horizon if it has one
        k = "tlroa" if h is not None else "roa"
    if k == "tlroa" and h is None:
        raise ValueError(
            "the model records no horizon for its 'tlroa' labels; pass horizon=... [s] to verify"
        )
    if h is not None and not (np.isfinite(float(h)) and float(h) > 0):
        raise ValueError(f"horizon must be positive and finite, got {h!r}")
    return k, None if h is None else float(h)


def _check_inputs(model, connectivity, n_verify, verify, system):
    for attr in ("predict", "lower_", "upper_"):
        if not hasattr(model, attr):
            raise ValueError(f"model must be a fitted surrogate (it has no {attr!r})")
    if connectivity not in CONNECTIVITIES:
        raise ValueError(f"connectivity must be one of {CONNECTIVITIES}, got {connectivity!r}")
    if isinstance(n_verify, bool) or int(n_verify) != n_verify or n_verify < 1:
        raise ValueError(f"n_verify must be a positive integer, got {n_verify!r}")
    sys_ = _model_system(model, system)
    if verify and sys_ is None:
        raise ValueError(
            "verify=True needs the system to label with: pass system=... (or a model that holds "
            "one), or verify=False"
        )
    if verify:
        fp_model, fp_sys = _model_fingerprint(model), getattr(sys_, "fingerprint", None)
        if fp_model is not None and fp_sys is not None and fp_model != fp_sys:
            raise ValueError(
                f"the model was trained for system fingerprint {fp_model}, but the system given "
                f"for verification has fingerprint {fp_sys}"
            )
        if getattr(sys_, "dim", len(model.lower_)) != len(model.lower_):
            raise ValueError(f"the system has dim {sys_.dim} but the model {len(model.lower_)}")
    return sys_


# ---------------------------------------------------------------------- the analysis
def _stats(labels: np.ndarray, n: int, z_grid: np.ndarray, unc: np.ndarray):
    """Per-component counts, centroids, boxes and mean uncertainty (labels 1..n)."""
    flat = labels.ravel()
    sel = flat > 0
    lab = flat[sel]
    zs = z_grid[sel]
    counts = np.bincount(lab, minlength=n + 1)[1:]
    d = zs.shape[1]
    cen = np.stack([np.bincount(lab, weights=zs[:, j], minlength=n + 1)[1:] for j in range(d)], 1) / counts[:, None]
    idx = np.arange(1, n + 1)
    lo = np.stack([np.atleast_1d(ndimage.minimum(zs[:, j], lab, idx)) for j in range(d)], 1)
    hi = np.stack([np.atleast_1d(ndimage.maximum(zs[:, j], lab, idx)) for j in range(d)], 1)
    u = unc.ravel()[sel]
    if np.all(np.isfinite(u)):
        mu = np.bincount(lab, weights=u, minlength=n + 1)[1:] / counts
    else:
        mu = np.full(n, np.nan)
    return counts, cen, lo, hi, mu


def _touching(labels: np.ndarray, outside: np.ndarray, structure: np.ndarray) -> set:
    """Labels of the components adjacent (under ``structure``) to ``outside`` nodes or the border."""
    pad = np.pad(outside, 1, constant_values=True)
    near = ndimage.binary_dilation(pad, structure=structure)[tuple(slice(1, -1) for _ in outside.shape)]
    return set(np.unique(labels[near & (labels > 0)]).tolist())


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


def _analyse(model, grid: SliceGrid, *, verify, system, connectivity, n_verify, threshold,
             equilibrium, kind, horizon, label_options) -> SliceReport:
    k = grid.ndim
    dim = grid.dim
    if len(model.lower_) != dim:
        raise ValueError(f"the slice lives in {dim} dimensions but the model in {len(model.lower_)}")
    zin = grid.z_in_domain
    mask = grid.mask
    pred = model.predict(zin) if threshold is None else model.predict(zin, threshold=threshold)
    pred = np.asarray(pred, dtype=bool).reshape(-1)
    proba = np.full(grid.shape, np.nan)
    unc = np.full(grid.shape, np.nan)
    if hasattr(model, "predict_proba"):
        proba[mask] = np.asarray(model.predict_proba(zin), dtype=np.float64).reshape(-1)
    if hasattr(model, "uncertainty"):
        unc[mask] = np.asarray(model.uncertainty(zin), dtype=np.float64).reshape(-1)
    stable = np.zeros(grid.shape, dtype=bool)
    stable[mask] = pred
    unstable = mask & ~stable

    face = ndimage.generate_binary_structure(k, 1)
    full = ndimage.generate_binary_structure(k, k)
    st_s, st_u = (face, full) if connectivity == "face" else (full, face)
    lab_s, n_s = ndimage.label(stable, structure=st_s)
    lab_u, n_u = ndimage.label(unstable, structure=st_u)
    edge_s = _touching(lab_s, ~mask, st_s)
    edge_u = _touching(lab_u, ~mask, st_u)

    z0 = _equilibrium(model, system, equilibrium, dim)
    z0p = dist0 = None
    main_label = 0
    if z0 is not None:
        s0 = grid.project(z0)[0]
        z0p = grid.lift(s0)[0]
        dist0 = float(np.linalg.norm(z0 - z0p))
        idx = grid.nearest_index(s0)
        if idx is not None and mask[idx]:
            main_label = int(lab_s[idx])

    comps: list[Component] = []
    if n_s:
        cnt, cen, lo, hi, mu = _stats(lab_s, n_s, grid.z, unc)
        for i in range(n_s):
            comps.append(Component(
                label=i + 1, cls="stable", role="main" if i + 1 == main_label else "island",
                n_cells=int(cnt[i]), volume=float(cnt[i] * grid.cell_volume), centroid=cen[i],
                bbox_lower=lo[i], bbox_upper=hi[i], mean_uncertainty=float(mu[i]),
                touches_edge=(i + 1) in edge_s,
            ))
        comps.sort(key=lambda c: (c.role != "main", -c.n_cells, c.label))
    hole_labels = [i for i in range(1, n_u + 1) if i not in edge_u]
    if hole_labels:
        cnt, cen, lo, hi, mu = _stats(lab_u, n_u, grid.z, unc)
        holes = [
            Component(
                label=i, cls="unstable", role="hole", n_cells=int(cnt[i - 1]),
                volume=float(cnt[i - 1] * grid.cell_volume), centroid=cen[i - 1], bbox_lower=lo[i - 1],
                bbox_upper=hi[i - 1], mean_uncertainty=float(mu[i - 1]), touches_edge=False,
            )
            for i in hole_labels
        ]
        comps += sorted(holes, key=lambda c: (-c.n_cells, c.label))

    label_kind = label_horizon = None
    if verify and comps:
        label_kind, label_horizon = _label_setting(model, kind, horizon)
        _verify(comps, lab_s, lab_u, grid, system, n_verify, label_kind, label_horizon, label_options or {})
    elif verify:
        label_kind, label_horizon = _label_setting(model, kind, horizon)

    fp = getattr(system, "fingerprint", None) if system is not None else None
    names = tuple(getattr(model, "names_", None) or getattr(system, "names", None) or (f"x{i + 1}" for i in range(dim)))
    units = tuple(getattr(model, "units_", None) or getattr(system, "units", None) or ("-",) * dim)
    thr = threshold if threshold is not None else getattr(model, "threshold_", None)
    if thr is None and hasattr(model, "threshold_"):
        thr = 0.5  # StabilitySurrogate.predict's default cut
    return SliceReport(
        grid=grid, stable=stable, proba=proba, uncertainty=unc, stable_labels=lab_s,
        unstable_labels=lab_u, components=comps, n_unstable_components=int(n_u),
        connectivity=connectivity, threshold=None if thr is None else float(thr), equilibrium=z0,
        equilibrium_projection=z0p, equilibrium_distance=dist0, verified=bool(verify),
        kind=label_kind, horizon=label_horizon, fingerprint=fp if fp is not None else _model_fingerprint(model),
        names=names, units=units,
    )


def _verify(comps, lab_s, lab_u, grid, system, n_verify, kind, horizon, label_options) -> None:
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
    y = _solver_labels(system, z, kind, horizon, label_options)
    at = 0
    for c in comps:
        n = len(picks[id(c)])
        got = y[at : at + n]
        c.checked_z = z[at : at + n].copy()
        at += n
        c.n_checked = n
        c.n_agree = int(got.sum()) if c.cls == "stable" else int((~got).sum())
        c.confirmed = bool(2 * c.n_agree > n)
    _check_separation(comps, lab_s, lab_u, grid, lambda zz: _solver_labels(system, zz, kind, horizon, label_options))


def _solver_labels(system, z, kind, horizon, label_options) -> np.ndarray:
    from solvers import label  # the oracle, imported only to check a finding

    if kind == "roa":
        opts = dict(label_options)
        if horizon is not None:
            opts.setdefault("roa_horizon", horizon)
        return np.asarray(label(system, z, kind="roa", **opts), dtype=bool)
    return np.asarray(label(system, z, horizon=horizon, kind="tlroa", **label_options), dtype=bool)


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
    y = label_fn(z).reshape(len(tasks), n_points)
    for (c, _, _), got in zip(tasks, y):
        same = got if c.cls == "stable" else ~got
        c.separated = not bool(same.all())
        if not c.separated:
            c.confirmed = False


# ---------------------------------------------------------------------- entry points
def find_islands(
    model,
    normal,
    intercept: float,
    resolution=None,
    bounds=None,
    verify: bool = True,
    system=None,
    connectivity: str = "face",
    n_verify: int = 5,
    *,
    threshold: float | None = None,
    equilibrium=None,
    kind: str | None = None,
    horizon: float | None = None,
    label_options: dict | None = None,
) -> SliceReport:
    """Components of the surrogate's stable set on the hyperplane ``normal . z = intercept``.

    Parameters
    ----------
    model : StabilitySurrogate or alike
        A fitted model with ``predict`` (and optionally ``predict_proba``, ``uncertainty``),
        ``lower_``, ``upper_``, ``names_``, ``units_``; its domain box bounds the slice.
    normal : array_like, shape (d,)
        Normal of the hyperplane; any non-zero length.
    intercept : float
        Right-hand side of ``normal . z = intercept``.
    resolution : int or sequence of int, optional
        Grid nodes per plane axis (default :func:`surrogate.slices.default_resolution`).
    bounds : (array_like, array_like), optional
        Grid extent in plane coordinates [slice units] (default: the whole intersection).
    verify : bool
        Check every reported component with the solver (see the module docstring).
    system : ODESystem, optional
        The system to verify with (default ``model.system``); also supplies the equilibrium.
    connectivity : {"face", "full"}
        Neighbourhood of the stable set (the unstable set uses the other one).
    n_verify : int
        Nodes labelled per component (fewer in a smaller component).
    threshold : float, optional
        Decision threshold passed to ``model.predict`` (default: the model's own).
    equilibrium : array_like, shape (d,), optional
        The equilibrium [coordinate units] (default the system's, else the one recorded in the
        model's metadata); its projection onto the slice marks the main component.
    kind : {"tlroa", "roa"}, optional
        Label kind of the check (default the model's ``metadata_["kind"]``; a model labelled
        some other way is checked with ``"tlroa"`` at its horizon, or ``"roa"`` without one).
    horizon : float, optional
        Horizon of the check [s] (default the model's ``metadata_["horizon"]``; for ``"roa"``
        it is the ``roa_horizon``).
    label_options : dict, optional
        Extra keyword arguments of :func:`solvers.label` (``ellipsoid``, ``rtol``, ...).

    Returns
    -------
    SliceReport

    Raises
    ------
    ValueError
        For a bad plane (see :func:`surrogate.slices.slice_grid`), an unknown connectivity, a
        bad ``n_verify``, ``verify=True`` without a system, or a system whose fingerprint
        differs from the model's.
    """
    sys_ = _check_inputs(model, connectivity, n_verify, verify, system)
    grid = slice_grid(model.lower_, model.upper_, normal, intercept, resolution, bounds)
    return _analyse(
        model, grid, verify=verify, system=sys_, connectivity=connectivity, n_verify=int(n_verify),
        threshold=threshold, equilibrium=equilibrium, kind=kind, horizon=horizon, label_options=label_options,
    )


def find_islands_2d(
    model,
    point=None,
    dir1=0,
    dir2=1,
    resolution=None,
    bounds=None,
    verify: bool = True,
    system=None,
    connectivity: str = "face",
    n_verify: int = 5,
    *,
    threshold: float | None = None,
    equilibrium=None,
    kind: str | None = None,
    horizon: float | None = None,
    label_options: dict | None = None,
) -> SliceReport:
    """Components of the surrogate's stable set on the 2-D plane through ``point`` along two directions.

    Parameters
    ----------
    model : StabilitySurrogate or alike
        As in :func:`find_islands`.
    point : array_like, shape (d,), optional
        A point of the plane [coordinate units]; default the equilibrium (the usual slice with
        the other states at their equilibrium values).
    dir1, dir2 : int or array_like, shape (d,)
        Spanning directions, coordinate indices or vectors (default the first two coordinates).
    resolution, bounds, verify, system, connectivity, n_verify, threshold, equilibrium, kind, horizon, label_options
        As in :func:`find_islands`; ``bounds`` are offsets from ``point`` along the
        (orthonormalised) directions [coordinate units].

    Returns
    -------
    SliceReport
    """
    sys_ = _check_inputs(model, connectivity, n_verify, verify, system)
    dim = len(model.lower_)
    z0 = _equilibrium(model, sys_, equilibrium, dim)
    if point is None:
        if z0 is None:
            raise ValueError("point is required when the model's equilibrium is unknown (pass point=... or system=...)")
        point = z0
    grid = plane_grid_2d(point, dir1, dir2, model.lower_, model.upper_, resolution, bounds)
    return _analyse(
        model, grid, verify=verify, system=sys_, connectivity=connectivity, n_verify=int(n_verify),
        threshold=threshold, equilibrium=z0, kind=kind, horizon=horizon, label_options=label_options,
    )
