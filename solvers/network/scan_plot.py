"""The picture of a multi-port scan: magnitude and phase of every ``Z_ij`` with the fit band marked.

matplotlib is imported inside the function (the solvers import without it) and only a
:class:`matplotlib.figure.Figure` is made, so no backend is chosen or switched here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_scan"]


def plot_scan(scan, fit=None, path=None, *, title: str | None = None):
    """Magnitude [Ohm] and phase [deg] of each entry ``Z_ij`` (``i <= j``) over frequency [Hz].

    Left: the whole scan on log axes with the fit band shaded; right: a zoom on the band
    (``fc +- 4 half-bands``) with the fitted ``r_ij + j 2 pi f L_ij`` (paper eq. 8) dashed.

    Parameters
    ----------
    scan : solvers.network.scan.Scan
    fit : solvers.network.scan.ScanFit, optional
        Draws the band and the fitted model.
    path : path, optional
        Also save the figure there.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    n = scan.n
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    fig = Figure(figsize=(12, 7), layout="constrained")
    ax = fig.subplots(2, 2, sharex="col")
    colors = [f"C{k % 10}" for k in range(len(pairs))]
    f = scan.f
    zoom = None
    if fit is not None:
        lo, hi = fit.fc - 4 * fit.half_band, fit.fc + 4 * fit.half_band
        zoom = (f >= lo) & (f <= hi)
        fz = np.linspace(max(lo, f[0]), min(hi, f[-1]), 200)
        Zm = fit.model(fz)
    for (i, j), c in zip(pairs, colors):
        z = scan.Z[:, i, j]
        lab = f"Z{i + 1}{j + 1}" + (f" ({scan.ports[i]})" if i == j else f" ({scan.ports[i]}-{scan.ports[j]})")
        ax[0, 0].loglog(f, np.abs(z), color=c, label=lab)
        ax[1, 0].semilogx(f, np.degrees(np.angle(z)), color=c)
        if zoom is not None and zoom.any():
            ax[0, 1].plot(f[zoom], np.abs(z[zoom]), "o", ms=3, color=c)
            ax[1, 1].plot(f[zoom], np.degrees(np.angle(z[zoom])), "o", ms=3, color=c)
            ax[0, 1].plot(fz, np.abs(Zm[:, i, j]), "--", color=c)
            ax[1, 1].plot(fz, np.degrees(np.angle(Zm[:, i, j])), "--", color=c)
    if fit is not None:
        for a in ax.flat:
            a.axvspan(fit.fc - fit.half_band, fit.fc + fit.half_band, color="0.85", zorder=0)
            a.axvline(fit.fc, color="0.5", lw=0.8)
        ax[0, 1].set_title(f"fit band {fit.fc:g} +- {fit.half_band:g} Hz: scan (dots), r + j 2 pi f L (dashed)")
    else:
        ax[0, 1].set_visible(False)
        ax[1, 1].set_visible(False)
    ax[0, 0].set_title(title or "multi-port impedance scan, grid source shorted")
    ax[0, 0].set_ylabel("|Z| [Ohm]")
    ax[1, 0].set_ylabel("phase [deg]")
    ax[0, 1].set_ylabel("|Z| [Ohm]")
    ax[1, 1].set_ylabel("phase [deg]")
    for a in ax[1]:
        a.set_xlabel("f [Hz]")
    for a in ax.flat:
        a.grid(alpha=0.3, which="both")
    ax[0, 0].legend(fontsize=7, ncol=max(1, len(pairs) // 8))
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
