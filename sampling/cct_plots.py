"""Figures of a clearing-time study: paper Fig. 8 (fault-on trajectory over the region) and Fig. 9."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from solvers.faults.clearing import fault_on_trajectory
from solvers.ode.integrator import integrate
from solvers.ode.system import DTYPE

__all__ = ["plot_fault_trajectory", "plot_clearing_traces"]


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
            p = model.predict_proba(G).reshape(resolution, resolution)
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
