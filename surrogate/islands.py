"""Islands and holes of a learned stable set on a slice, checked with an oracle.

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
component's edge) are labelled by an oracle the caller hands in, ``label_fn(z) -> bool array``
(this project's solver through :func:`solvers.labeller`, another simulator, a measurement); a
component is ``confirmed`` when the oracle agrees with its class on a majority of them, so a
surrogate artefact is not reported as a finding: an island or hole the oracle rejects takes the
role ``rejected`` (a surrogate error, counted as such; :meth:`SliceReport.summary`).
An island (or hole) is confirmed only when it is
also found apart from its nearest rival: the oracle labels a locally refined grid around both
(2 and 4 times finer by default) and a path through its set at full connectivity joins them
(``separation`` "joined", "separated" at a resolution, or "undecided";
:mod:`surrogate.island_checks`).
The main component, or without one the largest stable component, is the reference and is not
checked for separation.  Nothing here imports a solver.

Connectivity: ``"face"`` joins nodes that share a face (``ndimage.generate_binary_structure(k,
1)``), ``"full"`` also diagonal neighbours (``(k, k)``).  The stable set uses the chosen one and
the unstable set the other, the dual pair of digital topology: with the same connectivity for
both, a stable ring that is closed only through diagonal steps would have a hole that leaks out
through the same diagonal, and the counts would contradict each other.
"""

from __future__ import annotations

import numpy as np

from .island_checks import verify_components
from .slice_report import Component, SliceReport
from .slices import SliceGrid, plane_grid, slice_grid

__all__ = ["Component", "SliceReport", "find_islands", "find_islands_2d", "find_islands_through", "CONNECTIVITIES"]

CONNECTIVITIES = ("face", "full")


# ---------------------------------------------------------------------- resolution of inputs
def _model_fingerprint(model) -> str | None:
    fp = getattr(model, "fingerprint_", None)
    if fp is None:
        fp = ((getattr(model, "metadata_", None) or {}).get("system") or {}).get("fingerprint")
    return fp


def _equilibrium(model, equilibrium, dim: int) -> np.ndarray | None:
    if equilibrium is not None:
        z0 = np.asarray(equilibrium, dtype=np.float64).reshape(-1)
    else:
        desc = (((getattr(model, "metadata_", None) or {}).get("system") or {}).get("describe") or {})
        if desc.get("equilibrium") is None:
            return None
        z0 = np.asarray(desc["equilibrium"], dtype=np.float64).reshape(-1)
    if z0.size != dim or not np.all(np.isfinite(z0)):
        raise ValueError(f"equilibrium must be {dim} finite numbers, got {z0.tolist()}")
    return z0


def _check_refine(refine, max_refine_points) -> tuple:
    try:
        r = tuple(refine)
    except TypeError:
        raise ValueError(f"refine must be a sequence of integer factors >= 2, got {refine!r}") from None
    if not r or any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 2 for v in r):
        raise ValueError(f"refine must be a non-empty sequence of integer factors >= 2, got {refine!r}")
    if isinstance(max_refine_points, bool) or not isinstance(max_refine_points, (int, np.integer)) or max_refine_points < 1:
        raise ValueError(f"max_refine_points must be a positive integer, got {max_refine_points!r}")
    return tuple(int(v) for v in r)


def _check_inputs(model, connectivity, n_verify, verify, label_fn) -> None:
    for attr in ("predict", "lower_", "upper_"):
        if not hasattr(model, attr):
            raise ValueError(f"model must be a fitted surrogate (it has no {attr!r})")
    if connectivity not in CONNECTIVITIES:
        raise ValueError(f"connectivity must be one of {CONNECTIVITIES}, got {connectivity!r}")
    if isinstance(n_verify, bool) or int(n_verify) != n_verify or n_verify < 1:
        raise ValueError(f"n_verify must be a positive integer, got {n_verify!r}")
    if not verify:
        return
    if label_fn is None:
        raise ValueError(
            "verify=True needs the system to label with: pass label_fn=... (a callable z -> bool array, "
            "e.g. solvers.labeller(system, kind, horizon)), or verify=False"
        )
    if not callable(label_fn):
        raise ValueError(f"label_fn must be callable as label_fn(z) -> bool array, got {type(label_fn).__name__}")
    fp_model, fp_check = _model_fingerprint(model), getattr(label_fn, "fingerprint", None)
    if fp_model is not None and fp_check is not None and fp_model != fp_check:
        raise ValueError(
            f"the model was trained for system fingerprint {fp_model}, but the system given "
            f"for verification has fingerprint {fp_check}"
        )
    if getattr(label_fn, "dim", len(model.lower_)) != len(model.lower_):
        raise ValueError(f"the system has dim {label_fn.dim} but the model {len(model.lower_)}")


# ---------------------------------------------------------------------- the analysis
def _stats(labels: np.ndarray, n: int, z_grid: np.ndarray, unc: np.ndarray):
    """Per-component counts, centroids, boxes and mean uncertainty (labels 1..n)."""
    from scipy import ndimage  # here: scipy's import stays off every command's start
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
    from scipy import ndimage  # here: scipy's import stays off every command's start
    pad = np.pad(outside, 1, constant_values=True)
    near = ndimage.binary_dilation(pad, structure=structure)[tuple(slice(1, -1) for _ in outside.shape)]
    return set(np.unique(labels[near & (labels > 0)]).tolist())


def _analyse(model, grid: SliceGrid, *, verify, label_fn, connectivity, n_verify, threshold, equilibrium,
             refine=(2, 4), max_refine_points=100_000) -> SliceReport:
    from scipy import ndimage  # here: scipy's import stays off every command's start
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
    if hasattr(model, "stable_proba"):
        proba[mask] = np.asarray(model.stable_proba(zin), dtype=np.float64).reshape(-1)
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

    z0 = _equilibrium(model, equilibrium, dim)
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

    if verify and comps:
        verify_components(comps, lab_s, lab_u, grid, label_fn, n_verify, refine, max_refine_points)
        for c in comps:  # what the solver rejects is a surrogate error, not an island or a hole of the set
            if c.role in ("island", "hole") and c.verdict == "rejected":
                c.role = "rejected"

    fp = getattr(label_fn, "fingerprint", None) if verify else None
    names = tuple(getattr(model, "names_", None) or (f"x{i + 1}" for i in range(dim)))
    units = tuple(getattr(model, "units_", None) or ("-",) * dim)
    thr = threshold if threshold is not None else getattr(model, "threshold_", None)
    if thr is None and hasattr(model, "threshold_"):
        thr = 0.5  # StabilitySurrogate.predict's default cut
    return SliceReport(
        grid=grid, stable=stable, proba=proba, uncertainty=unc, stable_labels=lab_s,
        unstable_labels=lab_u, components=comps, n_unstable_components=int(n_u),
        connectivity=connectivity, threshold=None if thr is None else float(thr), equilibrium=z0,
        equilibrium_projection=z0p, equilibrium_distance=dist0, verified=bool(verify),
        kind=getattr(label_fn, "kind", None) if verify else None,
        horizon=getattr(label_fn, "horizon", None) if verify else None, fingerprint=fp if fp is not None else _model_fingerprint(model),
        names=names, units=units,
    )


# ---------------------------------------------------------------------- entry points
def find_islands(
    model,
    normal,
    intercept: float,
    resolution=None,
    bounds=None,
    verify: bool = True,
    label_fn=None,
    connectivity: str = "face",
    n_verify: int = 5,
    *,
    threshold: float | None = None,
    equilibrium=None,
    refine=(2, 4),
    max_refine_points: int = 100_000,
) -> SliceReport:
    """Components of the surrogate's stable set on the hyperplane ``normal . z = intercept``.

    Parameters
    ----------
    model : StabilitySurrogate or alike
        A fitted model with ``predict`` (and optionally ``stable_proba``, ``uncertainty``),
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
        Check every reported component with ``label_fn`` (see the module docstring).
    label_fn : callable, optional
        The oracle of the check, ``label_fn(z) -> bool array`` (True = stable) on points
        ``(n, d)`` [coordinate units]; required when ``verify``.  Any simulator or measurement
        will do; :func:`solvers.labeller` makes one from a system.  Its attributes ``kind``,
        ``horizon`` [s] and ``fingerprint``, where present, go into the report, and a
        ``fingerprint`` other than the model's is refused.
    connectivity : {"face", "full"}
        Neighbourhood of the stable set (the unstable set uses the other one).
    n_verify : int
        Nodes labelled per component (fewer in a smaller component).
    threshold : float, optional
        Decision threshold passed to ``model.predict`` (default: the model's own).
    equilibrium : array_like, shape (d,), optional
        The equilibrium [coordinate units] (default the one recorded in the model's metadata,
        ``metadata_["system"]["describe"]["equilibrium"]``); its projection onto the slice
        marks the main component.
    refine : sequence of int
        Refinement factors of the separation check (each >= 2); an island or hole is
        "separated" only when every level finds no path to its rival.
    max_refine_points : int
        Oracle labels per refinement level at most; components beyond it stay "undecided".

    Returns
    -------
    SliceReport

    Raises
    ------
    ValueError
        For a bad plane (see :func:`surrogate.slices.slice_grid`), an unknown connectivity, a
        bad ``n_verify``, ``verify=True`` without ``label_fn``, or a ``label_fn`` whose
        fingerprint differs from the model's.
    """
    _check_inputs(model, connectivity, n_verify, verify, label_fn)
    refine = _check_refine(refine, max_refine_points)
    grid = slice_grid(model.lower_, model.upper_, normal, intercept, resolution, bounds)
    return _analyse(
        model, grid, verify=verify, label_fn=label_fn, connectivity=connectivity, n_verify=int(n_verify),
        threshold=threshold, equilibrium=equilibrium, refine=refine, max_refine_points=int(max_refine_points),
    )


_OPTIONS = {"verify": True, "label_fn": None, "connectivity": "face", "n_verify": 5, "threshold": None,
            "equilibrium": None, "refine": (2, 4), "max_refine_points": 100_000}


def find_islands_through(model, point=None, dirs=(0, 1), resolution=None, bounds=None, **options) -> SliceReport:
    """Components of the surrogate's stable set on the k-D slice through ``point`` along ``dirs``.

    The slice for high-dimensional plants: a (d-1)-D grid is out of reach at d = 8, a 2-D or
    3-D slice through the equilibrium is not.

    Parameters
    ----------
    model : StabilitySurrogate or alike
        As in :func:`find_islands`.
    point : array_like, shape (d,), optional
        A point of the slice [coordinate units]; default the equilibrium (the usual slice with
        the other states at their equilibrium values).
    dirs : sequence of (int or array_like, shape (d,))
        Spanning directions, coordinate indices or vectors (default the first two coordinates);
        see :func:`surrogate.slices.plane_grid`.
    resolution, bounds
        As in :func:`find_islands`; ``bounds`` are offsets from ``point`` along the
        (orthonormalised) directions [coordinate units].
    **options
        ``verify``, ``label_fn``, ``connectivity``, ``n_verify``, ``threshold``, ``equilibrium``,
        ``refine``, ``max_refine_points``: keywords with the meaning and defaults of :func:`find_islands`.

    Returns
    -------
    SliceReport
    """
    unknown = sorted(set(options) - set(_OPTIONS))
    if unknown:
        raise TypeError(f"unexpected keyword arguments {unknown}; options are {sorted(_OPTIONS)}")
    o = {**_OPTIONS, **options}
    _check_inputs(model, o["connectivity"], o["n_verify"], o["verify"], o["label_fn"])
    refine = _check_refine(o["refine"], o["max_refine_points"])
    dim = len(model.lower_)
    z0 = _equilibrium(model, o["equilibrium"], dim)
    if point is None:
        if z0 is None:
            raise ValueError("point is required when the model's equilibrium is unknown (pass point=... or equilibrium=...)")
        point = z0
    grid = plane_grid(point, dirs, model.lower_, model.upper_, resolution, bounds)
    return _analyse(
        model, grid, verify=o["verify"], label_fn=o["label_fn"], connectivity=o["connectivity"],
        n_verify=int(o["n_verify"]), threshold=o["threshold"], equilibrium=z0, refine=refine,
        max_refine_points=int(o["max_refine_points"]),
    )


def find_islands_2d(model, point=None, dir1=0, dir2=1, resolution=None, bounds=None, **options) -> SliceReport:
    """Components of the surrogate's stable set on the 2-D plane through ``point`` along two directions.

    :func:`find_islands_through` with ``dirs=(dir1, dir2)``; see there for the parameters.
    """
    return find_islands_through(model, point, (dir1, dir2), resolution, bounds, **options)
