"""Pictures of basins: the labelled points coloured by attractor, and basin stability over a parameter."""

from __future__ import annotations

import numpy as np

from .attractors import AttractorLabels
from .basins import BasinStudy

__all__ = ["plot_basins", "plot_basin_study"]


def _axes_that_vary(z: np.ndarray) -> tuple[int, int]:
    """The first two coordinates the points spread in (a flat one, z = 0, says nothing)."""
    vary = [i for i in range(z.shape[1]) if np.ptp(z[:, i]) > 0]
    vary += [i for i in range(z.shape[1]) if i not in vary]
    return (vary[0], vary[1]) if len(vary) > 1 else (0, 0)


def plot_basins(labels: AttractorLabels, axes: tuple[int, int] | None = None, title: str | None = None):
    """The initial points coloured by the attractor they reach, in two of their coordinates.

    Parameters
    ----------
    labels : AttractorLabels
    axes : (int, int), optional
        The coordinates drawn (default: the first two the points spread in).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    z = labels.z
    i, j = _axes_that_vary(z) if axes is None else axes
    names = labels.coordinates[0]
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    colours = plt.get_cmap("tab10")
    shares = labels.counts()
    for k, a in enumerate(labels.attractors):
        on = labels.attractor == k
        if on.any():
            period = f", period {a.period:.3g} s" if np.isfinite(a.period) else ""
            ax.scatter(z[on, i], z[on, j], s=4, color=colours(k % 10),
                       label=f"{a.name}: {a.kind}{period} ({shares[a.name] / len(labels):.1%})")
    off = labels.attractor < 0
    if off.any():
        ax.scatter(z[off, i], z[off, j], s=6, color="black", marker="x", label=f"undecided ({off.mean():.1%})")
    ax.set_xlabel(names[i])
    ax.set_ylabel(names[j])
    ax.set_title(title or f"basins of {len(labels.attractors)} attractors, {len(labels)} points")
    ax.legend(fontsize=7, markerscale=3, loc="best")
    fig.tight_layout()
    return fig


def plot_basin_study(study: BasinStudy, title: str | None = None):
    """Each attractor's basin stability over the parameter, with two standard errors as bars.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    parameter = next(iter(study.columns))
    x = study.columns[parameter]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for key in study.columns:
        if key.startswith("share "):
            name = key[len("share "):]
            ax.errorbar(x, study.columns[key], yerr=2 * study.columns[f"standard_error {name}"], marker="o", ms=3,
                        capsize=2, label=name)
    unit = study.units.get(parameter)
    ax.set_xlabel(f"{parameter} [{unit}]" if unit else parameter)
    ax.set_ylabel("basin stability")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title or "basin stability over the parameter (bars: two standard errors)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
