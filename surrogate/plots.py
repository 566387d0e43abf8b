"""Pictures of a learned set: slices of the surrogate's stable set and its components.

Every function draws on matplotlib axes it creates (or is given) and returns the figure; axis
labels carry names and units (``x1 [rad]``).  The backend is the caller's: nothing here
switches it (pictures of solver output are in :mod:`sampling.plots`).
"""

from __future__ import annotations

import itertools

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["pair_grid"]


def pair_grid(dim: int, size: float = 3.0):
    """A figure with one panel per coordinate pair (i < j), laid out in rows of at most 3."""
    pairs = list(itertools.combinations(range(dim), 2))
    cols = min(3, len(pairs))
    rows = int(np.ceil(len(pairs) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(size * cols + 1, size * rows), squeeze=False, layout="constrained")
    for ax in axes.flat[len(pairs):]:
        ax.set_visible(False)
    return fig, list(zip(pairs, axes.flat))


# ---------------------------------------------------------------------- slices (paper Fig. 6 and 7)
__all__ += ["plot_slice", "plot_plane_cut_3d", "plot_slice_proba"]

_HOLE_STYLE = dict(marker="x", s=10, c="k", linewidths=0.6)

#: How each group of components is drawn: the solver's findings strongest, the surrogate's
#: fragments faint (``_groups``).
_GROUP_STYLE = {
    "main": dict(s=3, color="tab:green", alpha=0.9),
    "confirmed island": dict(s=3, color="tab:blue", alpha=0.9),
    "confirmed hole": dict(marker="x", s=12, c="k", linewidths=0.8),
    "reference": dict(s=3, color="tab:green", alpha=0.9),
    "joined fragment": dict(s=2, color="tab:cyan", alpha=0.35),
    "undecided": dict(s=2, color="tab:orange", alpha=0.5),
    "rejected (surrogate error)": dict(marker="x", s=6, c="0.55", linewidths=0.5, alpha=0.6),
    "island": dict(s=2, color="tab:blue", alpha=0.7),
    "hole": _HOLE_STYLE,
}


def _legend(ax) -> None:
    """A small legend whose scatter markers are all readable (tiny scatter points enlarged)."""
    leg = ax.legend(fontsize=7, loc="best")
    _enlarge(leg)


def _enlarge(leg) -> None:
    for h in leg.legend_handles:
        if hasattr(h, "set_sizes"):
            h.set_sizes([16])
        if hasattr(h, "set_alpha"):
            h.set_alpha(1.0)


def _group(report, c) -> str:
    """The legend group of a component: what the solver made of it, or the surrogate's role."""
    if not report.verified:
        if c.role == "island" and c is report.reference:
            return "reference"
        return {"main": "main", "hole": "hole"}.get(c.role, "island")
    v = c.verdict
    if v == "confirmed":
        if c.role == "main":
            return "main"
        if c.separation == "separated":
            return "confirmed island" if c.cls == "stable" else "confirmed hole"
        return "reference"
    return {"joined": "joined fragment", "undecided": "undecided"}.get(v, "rejected (surrogate error)")


def _groups(report, rng, max_points: int) -> list:
    """``(group, [(component, node indices), ...])`` in drawing order, the strongest last."""
    order = list(_GROUP_STYLE)[::-1]
    out: dict = {}
    for c in report.components:
        out.setdefault(_group(report, c), []).append((c, _component_cells(report, c, rng, max_points)))
    return [(g, out[g]) for g in order if g in out]


def _group_label(group: str, members: list) -> str:
    n = len(members)
    cells = sum(c.n_cells for c, _ in members)
    return f"{group} ({n}, {cells} nodes)" if n > 1 else f"{group} ({cells} nodes)"


def _component_cells(report, comp, rng, max_points: int) -> np.ndarray:
    """Flat node indices of a component, subsampled to at most ``max_points``."""
    labels = report.stable_labels if comp.cls == "stable" else report.unstable_labels
    idx = np.flatnonzero(labels.ravel() == comp.label)
    if len(idx) > max_points:
        idx = np.sort(rng.choice(idx, max_points, replace=False))
    return idx


def _scatter_groups(ax, groups, coords, labelled: bool = True) -> None:
    """Draw every group's nodes (``coords(indices) -> columns``), one legend entry per group."""
    for g, members in groups:
        idx = np.concatenate([i for _, i in members]) if members else np.zeros(0, int)
        ax.scatter(*coords(idx), rasterized=True, label=_group_label(g, members) if labelled else None,
                   **_GROUP_STYLE[g])


def _draw_slice_plane(ax, report, rng, max_points: int) -> None:
    """The slice's components in its own plane coordinates (2-D slices only)."""
    g = report.grid
    t = g.coords() + g.offsets
    outline = np.flatnonzero(g.mask.ravel())
    ax.scatter(t[outline, 0], t[outline, 1], s=1, c="0.9", rasterized=True, label="slice in the domain")
    _scatter_groups(ax, _groups(report, rng, max_points), lambda idx: (t[idx, 0], t[idx, 1]))
    if report.equilibrium_projection is not None:
        s0 = g.project(report.equilibrium_projection)[0] + g.offsets
        ax.plot(s0[0], s0[1], "r+", ms=8, label="equilibrium (projected)")
    labels = g.axis_labels(report.names, report.units)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_aspect("equal", adjustable="datalim")


def _draw_slice_3d(ax, report, rng, max_points: int) -> None:
    """A 3-D slice in its own plane coordinates (paper Fig. 7): the cross-section itself, not a projection."""
    g = report.grid
    t = g.coords() + g.offsets
    _scatter_groups(ax, _groups(report, rng, max_points), lambda idx: (t[idx, 0], t[idx, 1], t[idx, 2]),
                    labelled=False)
    if report.equilibrium_projection is not None:
        s0 = g.project(report.equilibrium_projection)[0] + g.offsets
        ax.scatter([s0[0]], [s0[1]], [s0[2]], marker="+", s=60, c="r")
    for k, (axis, text) in enumerate(zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel),
                                         g.axis_labels(report.names, report.units))):
        axis(f"s{k + 1}", fontsize=8)   # the full definitions stand in the title
    ax.tick_params(labelsize=6)
    ax.set_box_aspect(None, zoom=0.85)
    defs = "\n".join(g.axis_labels(report.names, report.units))
    ax.set_title(f"the cross-section itself, in 3-D (paper Fig. 7)\n{defs}", fontsize=7)


def _headline(report) -> str:
    """The figure's second title line: the solver's picture first, then the surrogate's fragments."""
    k = report.counts()
    if not report.verified:
        return (f"not checked with the solver: the surrogate shows {k['stable_components']} stable component(s), "
                f"{k['islands']} island(s), {k['holes']} hole(s)")
    frag = [f"{k[key]} {key}" for key in ("joined", "rejected", "undecided") if k[key]]
    return (f"solver confirms {k['confirmed_components']} stable component(s), {k['confirmed_islands']} island(s) "
            f"and {k['confirmed_holes']} hole(s) apart" + (f"; surrogate fragments: {', '.join(frag)}" if frag else ""))


def plot_slice(report, *, max_points: int = 20000, seed: int = 0, ax_pairs=None):
    """2-D projections of a slice's nodes on every coordinate pair, and the slice itself (paper Fig. 7).

    Components are drawn by what the solver made of them (a verified report): the main one and
    the islands and holes found apart strongest, fragments joined to a neighbour, undecided or
    rejected (surrogate errors) faint; an unverified report by the surrogate's roles.  The
    equilibrium's projection onto the slice is a red plus.  A 2-D slice gets a last panel in its
    own plane coordinates, a 3-D slice a 3-D view of the cross-section, where holes cannot hide
    behind projections.  The title leads with the solver's picture; the legend, one entry per
    group, sits outside the panels.

    Parameters
    ----------
    report : SliceReport
        From :func:`surrogate.islands.find_islands` or ``find_islands_2d``.
    max_points : int
        At most this many nodes drawn per component.
    seed : int
        Seed of the subsampling.
    ax_pairs : list of ((i, j), Axes), optional
        Panels to draw on (default a new figure; no plane or 3-D panel then).

    Returns
    -------
    matplotlib.figure.Figure
    """
    g = report.grid
    rng = np.random.default_rng(seed)
    fig = None
    extra = None
    if ax_pairs is None:
        pairs = list(itertools.combinations(range(g.dim), 2))
        n = len(pairs) + (g.ndim == 2)
        cols = 2 if n == 4 else min(3, n)
        rows = int(np.ceil(n / cols))
        solid = g.ndim == 3  # the 3-D cross-section gets a column of its own, all rows high
        fig = plt.figure(figsize=(3.4 * cols + 2.6 + 5.0 * solid, 3.2 * rows + 0.6), layout="constrained")
        gs = fig.add_gridspec(rows, cols + solid, width_ratios=[1] * cols + [1.6] * solid)
        axes = [fig.add_subplot(gs[k // cols, k % cols]) for k in range(len(pairs))]
        ax_pairs = list(zip(pairs, axes))
        if g.ndim == 2:
            extra = fig.add_subplot(gs[len(pairs) // cols, len(pairs) % cols])
        elif solid:
            extra = fig.add_subplot(gs[:, cols], projection="3d")
    labels = [f"{n} [{u}]" for n, u in zip(report.names, report.units)]
    groups = _groups(report, rng, max_points)
    for k, ((i, j), ax) in enumerate(ax_pairs):
        _scatter_groups(ax, groups, lambda idx: (g.z[idx, i], g.z[idx, j]), labelled=k == 0)
        if report.equilibrium_projection is not None:
            ax.plot(*report.equilibrium_projection[[i, j]], "r+", ms=8,
                    label="equilibrium (projected)" if k == 0 else None)
        ax.set_xlim(g.lower[i], g.upper[i])
        ax.set_ylim(g.lower[j], g.upper[j])
        ax.set_xlabel(labels[i])
        ax.set_ylabel(labels[j])
    if extra is not None and g.ndim == 2:
        _draw_slice_plane(extra, report, rng, max_points)
        extra.set_title("cross-section in plane coordinates", fontsize=9)
    elif extra is not None:
        _draw_slice_3d(extra, report, rng, max_points)
    first = ax_pairs[0][1]
    target = fig if fig is not None else first.figure
    handles, names = first.get_legend_handles_labels()
    if handles:
        if fig is not None:
            leg = fig.legend(handles, names, loc="outside right upper", fontsize=7, frameon=False)
        else:
            leg = first.legend(handles, names, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        _enlarge(leg)
    note = report.reference_note()
    target.suptitle(f"cross-section on the {report._plane()}\n{_headline(report)}" + (
        f"\n({note})" if note else ""), fontsize=10)
    return target


def _plane_in_box(normal: np.ndarray, intercept: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Vertices, in order, of the polygon where the plane ``normal . z = intercept`` cuts a 3-D box."""
    corners = np.array(list(itertools.product(*zip(lo, hi))), dtype=np.float64)
    f = corners @ normal - intercept
    pts = []
    for a, b in itertools.combinations(range(len(corners)), 2):
        if np.count_nonzero(corners[a] != corners[b]) == 1 and f[a] * f[b] <= 0 and f[a] != f[b]:
            pts.append(corners[a] + f[a] / (f[a] - f[b]) * (corners[b] - corners[a]))
    if len(pts) < 3:
        return np.zeros((0, 3))
    pts = np.array(pts)
    c = pts.mean(0)
    e1 = pts[np.argmax(np.linalg.norm(pts - c, axis=1))] - c
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal / np.linalg.norm(normal), e1)
    return pts[np.argsort(np.arctan2((pts - c) @ e2, (pts - c) @ e1))]


def plot_plane_cut_3d(
    points,
    normal,
    intercept: float,
    *,
    report=None,
    names=None,
    units=None,
    tol: float | None = None,
    max_points: int = 20000,
    seed: int = 0,
):
    """A 3-D set, a plane cutting it, its projection on the plane and the cross-section (paper Fig. 6).

    (a) the points of the set in 3-D with the plane; (b) all points projected orthogonally on
    the plane, which hides a hollow interior; (c) the cross-section, which shows it: the stable
    nodes of ``report`` (coloured by component, holes as crosses) or, without a report, the
    points within ``tol`` of the plane.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Points of the set, e.g. stable samples or a TLRoA point cloud [coordinate units].
    normal : array_like, shape (3,)
        Normal of the plane ``normal . z = intercept``.
    intercept : float
        Right-hand side of the plane equation.
    report : SliceReport, optional
        :func:`surrogate.islands.find_islands` on the same plane, for panel (c); also supplies
        names and units.
    names, units : sequence of str, optional
        Coordinate names and units (default from ``report``, else ``x1..x3`` and ``-``).
    tol : float, optional
        Half-thickness of the slab of points drawn in (c) without a report [coordinate units]
        (default 2 % of the points' extent).
    max_points : int
        At most this many points drawn per panel.
    seed : int
        Seed of the subsampling.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .slices import hyperplane_basis, plane_axis_labels

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points must have shape (n, 3) with n > 0, got {pts.shape}")
    if report is not None:
        names = names or report.names
        units = units or report.units
    names = tuple(names) if names is not None else ("x1", "x2", "x3")
    units = tuple(units) if units is not None else ("-",) * 3
    labels = [f"{n} [{u}]" for n, u in zip(names, units)]
    rng = np.random.default_rng(seed)
    if len(pts) > max_points:
        pts = pts[rng.choice(len(pts), max_points, replace=False)]
    nvec = np.asarray(normal, dtype=np.float64).reshape(-1)
    if report is not None:
        basis, point = report.grid.basis, report.grid.point
    else:
        basis, point = hyperplane_basis(nvec, intercept, anchor=pts.mean(0))
    unit_n = nvec / np.linalg.norm(nvec)
    c = float(intercept) / np.linalg.norm(nvec)

    fig = plt.figure(figsize=(15, 4.8), layout="constrained")
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    above = pts @ unit_n > c
    ax3.scatter(*pts[above].T, s=2, c="tab:blue", alpha=0.5, rasterized=True)
    ax3.scatter(*pts[~above].T, s=2, c="tab:cyan", alpha=0.3, rasterized=True)
    lo, hi = pts.min(0), pts.max(0)
    poly = _plane_in_box(nvec, float(intercept), lo, hi)
    if len(poly) >= 3:
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        ax3.add_collection3d(Poly3DCollection([poly], alpha=0.3, facecolor="tab:red", edgecolor="tab:red"))
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(lo[2], hi[2])
    ax3.set_xlabel(labels[0])
    ax3.set_ylabel(labels[1])
    ax3.set_zlabel(labels[2])
    ax3.set_box_aspect(None, zoom=0.85)  # room for the z label
    nv = ", ".join(f"{v:g}" for v in nvec)
    ax3.set_title(f"(a) the set and the plane [{nv}] . z = {float(intercept):g}", fontsize=9)

    plane_labels = plane_axis_labels(basis, names, units)
    offsets = basis @ point
    s = (pts - point) @ basis.T + offsets
    ax = fig.add_subplot(1, 3, 2)
    ax.scatter(s[:, 0], s[:, 1], s=1, c="tab:blue", alpha=0.3, rasterized=True)
    ax.set_xlabel(plane_labels[0])
    ax.set_ylabel(plane_labels[1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("(b) projection on the plane", fontsize=9)

    ax = fig.add_subplot(1, 3, 3)
    if report is not None:
        _draw_slice_plane(ax, report, rng, max_points)
        _legend(ax)
        k = report.counts()
        title = f"(c) cross-section: {k['stable_components']} component(s), {k['holes']} hole(s)"
    else:
        width = tol if tol is not None else 0.02 * float(np.linalg.norm(hi - lo))
        near = np.abs(pts @ unit_n - c) <= width
        ax.scatter(s[near, 0], s[near, 1], s=2, c="tab:green", rasterized=True)
        ax.set_xlabel(plane_labels[0])
        ax.set_ylabel(plane_labels[1])
        ax.set_aspect("equal", adjustable="datalim")
        title = f"(c) cross-section ({int(near.sum())} points within {width:.3g})"
    ax.set_title(title, fontsize=9)
    return fig


def plot_slice_proba(
    model,
    point=None,
    dir1=0,
    dir2=1,
    *,
    boundary=None,
    max_distance: float | None = None,
    resolution: int | None = None,
    bounds=None,
    threshold: float | None = None,
    system=None,
    ax=None,
):
    """The surrogate's P(stable) on a 2-D slice, with solver boundary points over it.

    Parameters
    ----------
    model : StabilitySurrogate or alike
        Needs ``stable_proba``, ``lower_``, ``upper_``, ``names_``, ``units_``.
    point : array_like, shape (d,), optional
        A point of the plane [coordinate units] (default the system's equilibrium).
    dir1, dir2 : int or array_like, shape (d,)
        Spanning directions (coordinate indices or vectors), see
        :func:`surrogate.slices.plane_grid_2d`.
    boundary : array_like, shape (n, d), optional
        Solver points to draw, e.g. the boundary of a reverse-time TLRoA [coordinate units];
        projected orthogonally onto the plane.
    max_distance : float, optional
        Draw only boundary points within this distance of the plane [coordinate units]
        (default all).
    resolution : int, optional
        Nodes per plane axis (default :func:`surrogate.slices.default_resolution` of 2).
    bounds : (array_like, array_like), optional
        Plot extent in plane coordinates (offsets from ``point``) [coordinate units].
    threshold : float, optional
        Level of the drawn decision contour (default the model's ``threshold_``, else 0.5).
    system : ODESystem, optional
        Supplies the default ``point`` (default ``model.system``).
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .slices import plane_grid_2d

    sys_ = system if system is not None else getattr(model, "system", None)
    if point is None:
        if sys_ is None:
            raise ValueError("point is required when no system (with an equilibrium) is given")
        point = sys_.z0
    g = plane_grid_2d(point, dir1, dir2, model.lower_, model.upper_, resolution, bounds)
    p = np.full(g.shape, np.nan)
    p[g.mask] = np.asarray(model.stable_proba(g.z_in_domain), dtype=np.float64).reshape(-1)
    t0, t1 = (ax_ + off for ax_, off in zip(g.axes, g.offsets))
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.2, 5), layout="constrained")
    mesh = ax.pcolormesh(t0, t1, p.T, cmap="RdYlGn", vmin=0, vmax=1, shading="nearest", rasterized=True)
    cut = threshold if threshold is not None else getattr(model, "threshold_", None)
    cut = 0.5 if cut is None else float(cut)
    if np.nanmin(p) < cut < np.nanmax(p):
        ax.contour(t0, t1, np.nan_to_num(p, nan=0.0).T, levels=[cut], colors="k", linewidths=1)
    (ax.figure if fig is None else fig).colorbar(mesh, ax=ax, label="P(stable) [-]")
    if boundary is not None:
        b = np.atleast_2d(np.asarray(boundary, dtype=np.float64))
        if b.shape[1] != g.dim:
            raise ValueError(f"boundary must have shape (n, {g.dim}), got {b.shape}")
        s = g.project(b)
        if max_distance is not None:
            keep = np.linalg.norm(b - g.lift(s), axis=1) <= max_distance
            s = s[keep]
        s = s + g.offsets
        ax.scatter(s[:, 0], s[:, 1], s=4, c="k", marker=".", label=f"solver boundary ({len(s)})")
        ax.legend(fontsize=8, loc="upper right")
    ax.plot(*(g.project(point)[0] + g.offsets), "b+", ms=10)
    labels = g.axis_labels(model.names_, model.units_)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(f"P(stable) on the slice through [{', '.join(f'{v:.3g}' for v in g.point)}], "
                 f"decision at {cut:g}", fontsize=9)
    return fig if fig is not None else ax.figure
