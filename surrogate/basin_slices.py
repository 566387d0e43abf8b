"""The basins on a plane: a basin surrogate's classes over a 2-D slice of its box, and their picture.

:func:`basin_slice` evaluates a :class:`~surrogate.basin_model.BasinSurrogate` on a regular grid of
the plane through a point spanned by two directions (:func:`surrogate.slices.plane_grid_2d`; for a
2-D system, the whole box): each node's most probable class, its top probability, and whether a
verified query would ask the solver there (top probability below the model's calibrated
confidence).  The share of the slice's area each class covers comes with it.  With ``verify``, the
solver answers at the unsure nodes, so the picture is the solver's wherever the model is not sure.
:func:`plot_basin_slice` draws it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .slices import SliceGrid, plane_axis_labels, plane_grid_2d

__all__ = ["BasinSlice", "basin_slice", "plot_basin_slice"]


@dataclass(frozen=True)
class BasinSlice:
    """A basin surrogate on a 2-D slice.

    Attributes
    ----------
    grid : SliceGrid
        The nodes (``grid.mask`` marks those inside the box).
    classes : tuple of str
    label : ndarray of int, shape ``grid.shape``
        Each node's class index into ``classes`` (-1 outside the box, or where the solver's answer
        is no class, such as an undecided run).
    top : ndarray, shape ``grid.shape``
        The model's top class probability [-] (NaN outside the box).
    unsure : ndarray of bool, shape ``grid.shape``
        Nodes whose top probability lies below the confidence (the solver's with ``verify``).
    confidence : float or None
        The confidence used.
    axis_labels : list of str
    """

    grid: SliceGrid
    classes: tuple
    label: np.ndarray
    top: np.ndarray
    unsure: np.ndarray
    confidence: float | None
    axis_labels: list

    def shares(self) -> dict:
        """Each class's share of the slice's nodes inside the box [-]."""
        inside = max(int(self.grid.mask.sum()), 1)
        return {c: float(np.sum(self.label == k)) / inside for k, c in enumerate(self.classes)}


def basin_slice(model, point=None, dir1=0, dir2=1, *, resolution: int = 201, verify=None,
                confidence: float | None = None) -> BasinSlice:
    """The model's classes on the plane through ``point`` spanned by ``dir1`` and ``dir2``.

    Parameters
    ----------
    model : BasinSurrogate
        Fitted.
    point : array_like, shape (dim,), optional
        A point of the plane [coordinate units]; default the centre of the box.
    dir1, dir2 : int or array_like
        Coordinate indices or direction vectors spanning the plane.
    resolution : int
        Nodes per axis.
    verify : callable or bool, optional
        The solver answers at the unsure nodes (:meth:`BasinSurrogate.answer`).
    confidence : float, optional
        The top probability below which a node is unsure (default ``verify_confidence_``; without
        one, no node is).

    Returns
    -------
    BasinSlice
    """
    model._check_fitted()
    lo, hi = model.lower_, model.upper_
    p = (lo + hi) / 2 if point is None else point
    grid = plane_grid_2d(p, dir1, dir2, lo, hi, resolution)
    inside = grid.mask.reshape(-1)
    c = confidence if confidence is not None else getattr(model, "verify_confidence_", None)
    ans = model.answer(grid.z[inside], verify=verify, confidence=c, out_of_domain="ignore")
    index = {name: k for k, name in enumerate(model.classes_)}
    label = np.full(inside.size, -1, dtype=np.int64)
    label[inside] = [index.get(str(v), -1) for v in ans.label]
    top = np.full(inside.size, np.nan)
    top[inside] = ans.proba.max(1)
    unsure = np.zeros(inside.size, dtype=bool)
    if c is not None:
        unsure[inside] = ans.proba.max(1) < float(c)
    return BasinSlice(grid, tuple(model.classes_), label.reshape(grid.shape), top.reshape(grid.shape),
                      unsure.reshape(grid.shape), None if c is None else float(c),
                      plane_axis_labels(grid.basis, model.names_, model.units_))


def plot_basin_slice(sl: BasinSlice, *, ax=None, title: str | None = None, show_unsure: bool = True):
    """The slice's classes as coloured cells, the unsure ones hatched grey; returns the figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 5.2))
    else:
        fig = ax.figure
    colours = [plt.get_cmap("tab10")(k % 10) for k in range(len(sl.classes))]
    img = np.ma.masked_less(sl.label.astype(float), 0)
    # the axis labels name the quantities basis_j . z = basis_j . point + s_j
    a0, a1 = (ax_ + float(b @ sl.grid.point) for ax_, b in zip(sl.grid.axes, sl.grid.basis))
    extent = (a0[0], a0[-1], a1[0], a1[-1])
    ax.imshow(img.T, origin="lower", extent=extent, aspect="auto", interpolation="nearest",
              cmap=ListedColormap(colours), vmin=-0.5, vmax=len(sl.classes) - 0.5)
    shares = sl.shares()
    handles = [Patch(color=colours[k], label=f"{c} ({shares[c]:.1%})") for k, c in enumerate(sl.classes)]
    if show_unsure and sl.unsure.any():
        ax.contourf(a0, a1, sl.unsure.T.astype(float), levels=[0.5, 1.5], colors="none", hatches=["...."])
        share = sl.unsure.sum() / max(int(sl.grid.mask.sum()), 1)
        handles.append(Patch(facecolor="white", edgecolor="grey", hatch="....",
                             label=f"unsure below {sl.confidence:.3g} ({share:.1%})"))
    ax.set_xlabel(sl.axis_labels[0])
    ax.set_ylabel(sl.axis_labels[1])
    ax.legend(handles=handles, fontsize=7, loc="best")
    ax.set_title(title or f"basins of {len(sl.classes)} attractors on a slice")
    fig.tight_layout()
    return fig
