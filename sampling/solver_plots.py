"""Pictures of solver output: the initial-region ellipsoid and reverse-time TLRoA point clouds.

Projections on every coordinate pair (paper Fig. 4 and 5), drawn with the panel layout of
:func:`surrogate.plots.pair_grid`; each function returns the figure.  The backend is the
caller's (nothing here switches it).
"""

from __future__ import annotations

import numpy as np

from surrogate.plots import pair_grid

__all__ = ["plot_tlroa", "plot_ellipsoid_projections", "ellipse_projection"]


def ellipse_projection(center, P, level, i: int, j: int, n: int = 200) -> np.ndarray:
    """Outline of the projection of ``{(z-c)^T P (z-c) <= level}`` on coordinates (i, j), (n, 2)."""
    S = np.linalg.inv(P) * level          # shape matrix of the ellipsoid
    Sij = S[np.ix_([i, j], [i, j])]       # its projection is the ellipse with this shape matrix
    L = np.linalg.cholesky(Sij)
    a = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)])
    return (np.asarray(center)[[i, j]][:, None] + L @ circle).T


def plot_ellipsoid_projections(ellipsoid, system, ax_pairs=None):
    """Projections of the initial ellipsoid on every coordinate pair (paper Fig. 4)."""
    fig = None
    if ax_pairs is None:
        fig, ax_pairs = pair_grid(system.dim)
    for (i, j), ax in ax_pairs:
        e = ellipse_projection(ellipsoid.center, ellipsoid.P, ellipsoid.level, i, j)
        ax.fill(e[:, 0], e[:, 1], alpha=0.3, color="tab:green", label="initial region")
        ax.plot(e[:, 0], e[:, 1], color="tab:green")
        ax.plot(*ellipsoid.center[[i, j]], "k+")
        ax.set_xlabel(system.labels[i])
        ax.set_ylabel(system.labels[j])
    if fig is not None:
        fig.suptitle(f"initial region, level {ellipsoid.level:g}")
    return fig if fig is not None else ax_pairs[0][1].figure


def plot_tlroa(result, system, *, max_points: int = 20000, domain: bool = True, seed: int = 0):
    """Projections of a reverse-time TLRoA point cloud on every coordinate pair (paper Fig. 5).

    Interior samples are coloured by their time-to-region ``s`` [s]; boundary points (s = T) are
    black.  With ``domain=True`` the axes are limited to the system's domain box.
    """
    rng = np.random.default_rng(seed)
    pts, s = result.interior, result.interior_time
    if len(pts) > max_points:
        keep = rng.choice(len(pts), max_points, replace=False)
        pts, s = pts[keep], s[keep]
    fig, ax_pairs = pair_grid(system.dim)
    sc = None
    for (i, j), ax in ax_pairs:
        sc = ax.scatter(pts[:, i], pts[:, j], c=s, s=2, cmap="viridis", vmin=0, vmax=result.horizon, rasterized=True)
        b = result.boundary
        ax.scatter(b[:, i], b[:, j], s=3, c="k", label=f"boundary (s = {result.horizon:g} s)", rasterized=True)
        ax.plot(*system.z0[[i, j]], "r+", ms=10)
        if domain:
            ax.set_xlim(system.lower[i], system.upper[i])
            ax.set_ylim(system.lower[j], system.upper[j])
        ax.set_xlabel(system.labels[i])
        ax.set_ylabel(system.labels[j])
    if sc is not None:
        fig.colorbar(sc, ax=[a for _, a in ax_pairs], label="time to initial region s [s]")
    fig.suptitle(f"reverse-time TLRoA, T = {result.horizon:g} s, {result.initial.shape[0]} runs")
    return fig
