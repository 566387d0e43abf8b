"""The pictures of ``sampling``: solver output, training runs and clearing-time studies.

- the initial-region ellipsoid and reverse-time TLRoA point clouds on every coordinate pair
  (paper Figs. 4 and 5), with the panel layout of :func:`surrogate.plots.pair_grid`;
- a training run's learning curve and labelled points;
- a clearing-time study: the fault-on trajectory over the region (Fig. 8) and the post-fault
  traces on both sides of each window edge (Fig. 9).

Each function returns the figure; the backend is the caller's (nothing here switches it).
Pictures of a learned set alone are :mod:`surrogate.plots`, of a frequency scan
:mod:`solvers.network.scan_plot`.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from solvers.faults.clearing import fault_on_trajectory
from solvers.ode.integrator import integrate
from solvers.ode.system import DTYPE
from surrogate.plots import pair_grid

__all__ = ["plot_tlroa", "plot_ellipsoid_projections", "ellipse_projection", "plot_learning_curve",
           "plot_labelled_points", "plot_fault_trajectory", "plot_clearing_traces"]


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


def plot_learning_curve(history, path=None):
    """Validation accuracy against labels used, active learning and uniform baseline."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for ax, key, title in ((axes[0], "val_uniform", "uniform points"), (axes[1], "val_band", "boundary band")):
        for rows, name, style in ((history.rounds, "active learning", "o-"), (history.baseline, "uniform baseline", "s--")):
            if rows:
                ax.plot([r["labels_used"] for r in rows], [100 * r[key]["accuracy"] for r in rows], style, label=name)
        ax.set_xlabel("labels used [-]")
        ax.set_ylabel("accuracy [%]")
        ax.set_title(f"validation accuracy, {title}")
        ax.grid(alpha=0.3)
        ax.legend()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_labelled_points(system, z, y, path=None, max_points: int = 20000, seed: int = 0):
    """2-D projections of the labelled points on every coordinate pair (stable green, unstable grey)."""
    rng = np.random.default_rng(seed)
    if len(z) > max_points:
        keep = rng.choice(len(z), max_points, replace=False)
        z, y = z[keep], y[keep]
    fig, pairs = pair_grid(system.dim)
    for (i, j), ax in pairs:
        ax.scatter(z[~y, i], z[~y, j], s=1, c="0.6", label="unstable", rasterized=True)
        ax.scatter(z[y, i], z[y, j], s=1, c="tab:green", label="stable", rasterized=True)
        ax.set_xlim(system.lower[i], system.upper[i])
        ax.set_ylim(system.lower[j], system.upper[j])
        ax.set_xlabel(system.labels[i])
        ax.set_ylabel(system.labels[j])
    pairs[0][1].legend(markerscale=8, loc="upper right")
    fig.suptitle(f"labelled points ({len(z)} shown)")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_fault_trajectory(scenario, samples, estimate, model=None, resolution: int = 80):
    """Fig. 8: the fault-on trajectory (as post-fault states) over the region's 2-D projections.

    One panel per coordinate pair (angle, frequency) of each converter (for a plain system, per
    consecutive pair).  The background is the surrogate's P(stable) on the slice through the
    equilibrium (where ``model`` is given); exits and re-entries are marked.
    """
    sc = scenario
    post = sc.post_fault
    on = samples.t <= estimate.t_max + 1e-12
    t = samples.t[on]
    zp = (sc.to_post_fault(samples.at(t), torch.as_tensor(t, dtype=DTYPE)) if samples.z_post is None
          else samples.z_post[torch.as_tensor(on)]).numpy()
    dim = post.dim
    pairs = [(k, k + 1) for k in range(0, dim - 1, 2)] or [(0, 0)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.5 * len(pairs), 4.5), squeeze=False)
    edges = [e for e, _ in estimate.edges]
    ze = sc.to_post_fault(samples.at(edges), torch.as_tensor(edges, dtype=DTYPE)).numpy() if edges else None
    for ax, (i, j) in zip(axes[0], pairs):
        if model is not None:
            gi = np.linspace(post.lower[i], post.upper[i], resolution)
            gj = np.linspace(post.lower[j], post.upper[j], resolution)
            G = np.tile(post.z0, (resolution * resolution, 1))
            A, Bm = np.meshgrid(gi, gj)
            G[:, i], G[:, j] = A.ravel(), Bm.ravel()
            p = model.stable_proba(G).reshape(resolution, resolution)
            ax.contourf(A, Bm, p, levels=np.linspace(0, 1, 11), cmap="RdYlGn", alpha=0.5)
            ax.contour(A, Bm, p, levels=[0.5], colors="k", linewidths=1)
        st = estimate.stable
        ax.plot(zp[:, i], zp[:, j], "-", color="0.3", lw=0.8)
        ax.plot(zp[st, i], zp[st, j], ".", color="tab:green", ms=2, label="cleared: stable")
        ax.plot(zp[~st, i], zp[~st, j], ".", color="tab:red", ms=2, label="cleared: unstable")
        if ze is not None:
            for (e, kind), z in zip(estimate.edges, ze):
                ax.plot(z[i], z[j], "v" if kind == "exit" else "^", color="k", ms=8)
                ax.annotate(f"{kind} {e * 1e3:.1f} ms", (z[i], z[j]), textcoords="offset points", xytext=(5, 5))
        ax.set_xlabel(post.labels[i])
        ax.set_ylabel(post.labels[j])
    axes[0][0].legend(loc="best", fontsize=8)
    fig.suptitle(f"{sc.name}: fault-on trajectory mapped to post-fault states (Fig. 8)")
    fig.tight_layout()
    return fig


def plot_clearing_traces(scenario, edges, delta: float = 1e-3, duration: float = 3.0, coordinate: int = 1,
                         n_points: int = 600, samples=None):
    """Fig. 9: ``x2`` (the WT PLL frequency) for clearing just inside and just outside each edge.

    Parameters
    ----------
    edges : sequence of float
        Edge clearing times [s].
    delta : float
        Offset either side of each edge [s].
    duration : float
        Post-fault time shown [s].
    samples : FaultOnSamples, optional
        The fault-on trajectory (:func:`solvers.faults.clearing.fault_on_samples`); default: fault-on runs here.
    """
    sc = scenario

    def fault_on(t):
        return samples.at(t) if samples is not None and samples.covers(t) else fault_on_trajectory(sc, t)[0]

    fig, ax = plt.subplots(figsize=(7, 4))
    tcs = sorted({max(0.0, e + s * delta) for e in edges for s in (-1, 1)})
    if tcs:
        z_fo = fault_on(tcs)
        zp = sc.to_post_fault(z_fo, torch.as_tensor(tcs, dtype=DTYPE))
        te = np.linspace(0, duration, n_points)
        post = integrate(sc.post_fault, zp, 0.0, duration, rtol=1e-7, atol=1e-7, t_eval=te)
        for k, tc in enumerate(tcs):
            tf = np.linspace(0, tc, max(2, int(200 * tc / max(tcs)) + 2))
            zf = fault_on(tf)
            ax.plot(np.r_[tf, tc + te], np.r_[zf[:, coordinate].numpy(), post.z_eval[k, :, coordinate].numpy()],
                    lw=0.9, label=f"tc = {tc * 1e3:.1f} ms")
    ax.set_xlabel("t [s] (fault at 0)")
    ax.set_ylabel(sc.post_fault.labels[coordinate])
    ax.legend(fontsize=8)
    ax.set_title(f"{sc.name}: clearing just inside and outside each edge (Fig. 9)")
    fig.tight_layout()
    return fig
