"""Charts of a study (:mod:`solvers.studies.design`): the CCT against one field, a CCT map over two.

matplotlib is imported inside the function (the solvers import without it) and only a
:class:`matplotlib.figure.Figure` is made, so no backend is chosen or switched here.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_cct"]


def _label(table, key: str) -> str:
    unit = table.units.get(key, "")
    return f"{key} [{unit}]" if unit else key


def plot_cct(table, path=None, *, fields=None, title: str | None = None):
    """The CCT of every point of a study [ms].

    One varied field: the CCT against it.  Two fields on a grid: a heat map over both, points
    stable up to t_max coloured at t_max and marked with white triangles, points without an
    equilibrium in grey.  Otherwise (more
    fields, a Sobol design): the CCT against each field, one panel per field.

    Parameters
    ----------
    table : solvers.studies.StudyTable
    path : path, optional
        Also save the figure there.
    fields : sequence of str, optional
        The fields to draw against (default: every varied field).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    s = table.study
    keys = [v.field for v in s.vary] if fields is None else list(fields)
    unknown = [k for k in keys if k not in table.columns]
    if unknown:
        raise ValueError(f"plot_cct: {unknown[0]!r} is not a column of the study (fields: "
                         f"{', '.join(v.field for v in s.vary)})")
    cct = np.asarray(table.columns["cct"], float)
    beyond = np.asarray(table.columns["stable_up_to_t_max"], bool)
    none = np.asarray(table.columns["status"]) != "ok"
    t_max = 1e3 * s.t_max
    heat = len(keys) == 2 and s.design == "grid" and len(s.vary) == 2
    fig = Figure(figsize=(6.4, 5.0) if heat or len(keys) == 1 else (4.2 * len(keys), 3.8), layout="constrained")
    if heat:
        ax = fig.subplots()
        x, y = (next(v.values for v in s.vary if v.field == k) for k in keys)
        shape = (len(s.vary[0].values), len(s.vary[1].values))
        grid = np.where(beyond, t_max, cct).reshape(shape)
        if keys[0] != s.vary[0].field:
            grid = grid.T
        mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(grid).T, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label="CCT [ms]")
        ax.set_facecolor("0.8")  # no equilibrium
        b = beyond.reshape(shape) if keys[0] == s.vary[0].field else beyond.reshape(shape).T
        if b.any():
            xx, yy = np.meshgrid(x, y, indexing="ij")
            ax.scatter(xx[b], yy[b], marker="^", color="w", s=12, label=f"stable up to t_max = {t_max:g} ms")
            ax.legend(loc="upper right", fontsize="small")
        ax.set_xlabel(_label(table, keys[0]))
        ax.set_ylabel(_label(table, keys[1]))
    else:
        axes = np.atleast_1d(fig.subplots(1, len(keys), sharey=True))
        for ax, k in zip(axes, keys):
            xv = np.asarray(table.columns[k], float)
            o = np.argsort(xv, kind="stable")
            ok = ~none[o] & ~beyond[o]
            style = "o-" if len(keys) == 1 and s.design == "grid" and len(s.vary) == 1 else "o"
            ax.plot(xv[o][ok], cct[o][ok], style, ms=3, label="CCT")
            if beyond.any():
                ax.plot(xv[beyond], np.full(beyond.sum(), t_max), "^", ms=4, label="stable up to t_max")
            if none.any():
                ax.plot(xv[none], np.zeros(none.sum()), "x", color="0.5", ms=4, label="no equilibrium")
            ax.set_xlabel(_label(table, k))
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("CCT [ms]")
        if beyond.any() or none.any():
            axes[0].legend(fontsize="small")
    fig.suptitle(title or f"{s.name}: critical clearing time ({table.columns['cct'].size} points)")
    if path is not None:
        fig.savefig(path, dpi=130)
    return fig
