"""The result of :func:`surrogate.find_islands`: a slice's components, as a table or JSON.

:class:`Component` is one connected component of the stable or the unstable nodes of a slice;
:class:`SliceReport` holds the slice's grid, the surrogate's decision on it, every reported
component and how they were checked.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from .slices import SliceGrid

__all__ = ["Component", "SliceReport"]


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
        ``n_agree > n_checked / 2`` and, for an island or a hole, ``separation == "separated"``;
        None when not verified.
    separation : {"joined", "separated", "undecided"} or None
        For an island or a hole, whether the oracle's set joins it to its rival (the nearest
        other stable component; for a hole the outer unstable set) on a locally refined grid at
        full connectivity (:mod:`surrogate.island_checks`); None when not checked (the
        reference component: the main one, else the largest stable one; a component the
        oracle did not confirm; no verification).
    separation_h : float or None
        For ``"separated"``: the finest node spacing at which no path was found [slice units].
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
    separation: str | None = None
    separation_h: float | None = None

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
            "separation": self.separation,
            "separation_h": self.separation_h,
            "checked_z": np.asarray(self.checked_z).tolist(),
        }


def _confirmation(c: Component) -> str:
    """The table's "confirmed" cell: yes (with the resolution of the separation), NO, undecided."""
    if c.confirmed is None:
        return "-"
    if c.separation == "joined":
        return "NO joined"
    if c.separation == "undecided":
        return "undecided"
    if not c.confirmed:
        return "NO"
    return "yes" if c.separation_h is None else f"yes, h={c.separation_h:.3g}"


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

        head = (f"{'#':>3}  {'role':6}  {'class':8}  {'cells':>8}  {'volume':>10}  {'mean unc.':>9}  {'solver':>7}  "
                f"{'confirmed':16}  centroid")
        lines += [head, "-" * len(head)]
        for n, c in enumerate(self.components[:max_rows]):
            solver = f"{c.n_agree}/{c.n_checked}" if c.confirmed is not None else "-"
            conf = _confirmation(c)
            unc = "n/a" if not np.isfinite(c.mean_uncertainty) else f"{c.mean_uncertainty:.3g}"
            cen = ", ".join(f"{nm}={num(v, i)}" for i, (nm, v) in enumerate(zip(self.names, c.centroid)))
            lines.append(
                f"{n + 1:>3}  {c.role:6}  {c.cls:8}  {c.n_cells:>8d}  {c.volume:>10.4g}  {unc:>9}  {solver:>7}  {conf:16}  {cen}"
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
            bad = [str(i + 1) for i, c in enumerate(self.components) if not c.confirmed and c.separation != "undecided"]
            open_ = [str(i + 1) for i, c in enumerate(self.components) if c.separation == "undecided"]
            h = "default horizon" if self.horizon is None else f"horizon {self.horizon:g} s"
            parts = ([f"NOT confirmed: #{', #'.join(bad)}"] if bad else []) + (
                [f"separation undecided: #{', #'.join(open_)}"] if open_ else [])
            summary += f"; solver ({self.kind}, {h}): " + ("; ".join(parts) if parts else "all confirmed")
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
