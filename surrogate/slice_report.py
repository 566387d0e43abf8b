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
    role : {"main", "island", "hole", "rejected"}
        ``main``: the stable component holding the equilibrium's projection; ``island``: any
        other stable component; ``hole``: an unstable component touching no edge of the slice;
        ``rejected``: an island or hole of the surrogate whose checked nodes the solver puts,
        mostly or all, in the other class (a surrogate error, not part of the set's picture;
        only in verified reports).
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

    @property
    def verdict(self) -> str | None:
        """What the solver made of it: ``"confirmed"``, ``"joined"``, ``"undecided"``, ``"rejected"``; None unchecked.

        ``rejected``: at most half of its checked nodes agree with its class; ``joined``: they
        agree but the solver's set joins it to its rival on a finer grid; ``undecided``: they
        agree but the separation check could not decide; ``confirmed``: they agree and, for an
        island or a hole, it is found apart.
        """
        if self.confirmed is None:
            return None
        if 2 * self.n_agree <= self.n_checked:
            return "rejected"
        if self.separation in ("joined", "undecided"):
            return self.separation
        return "confirmed" if self.confirmed else "rejected"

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
            "verdict": self.verdict,
            "separation": self.separation,
            "separation_h": self.separation_h,
            "checked_z": np.asarray(self.checked_z).tolist(),
        }


def _confirmation(c: Component) -> str:
    """The table's "solver says" cell: confirmed (with the spacing that separates it), joined, rejected, undecided."""
    v = c.verdict
    if v is None:
        return "-"
    if v == "confirmed" and c.separation_h is not None:
        return f"apart, h={c.separation_h:.3g}"
    return {"confirmed": "confirmed", "joined": "joined (finer grid)", "rejected": "rejected (error)",
            "undecided": "undecided"}[v]


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")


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
    def reference(self) -> Component | None:
        """The component the others are islands of: the main one, else the largest stable one (None if none)."""
        stable = [c for c in self.components if c.cls == "stable"]
        return self.main or max(stable, key=lambda c: c.n_cells, default=None)

    @property
    def rejected(self) -> list:
        """Surrogate fragments the solver rejected (role ``rejected``): errors of the surrogate."""
        return [c for c in self.components if c.role == "rejected"]

    def with_verdict(self, verdict: str) -> list:
        """The components with :attr:`Component.verdict` ``verdict``."""
        return [c for c in self.components if c.verdict == verdict]

    @property
    def all_confirmed(self) -> bool | None:
        """True when the solver confirmed every reported component; None when not verified."""
        if not self.verified:
            return None
        return all(bool(c.confirmed) for c in self.components)

    def counts(self) -> dict:
        """What the slice shows, the solver's picture first (``None`` entries when not verified).

        ``confirmed_components``: stable components the solver confirms (the reference one
        included); ``confirmed_islands`` / ``confirmed_holes``: islands and holes it finds apart;
        ``joined``, ``rejected``, ``undecided``: the surrogate's other fragments; and the
        surrogate's own counts ``stable_components``, ``islands``, ``holes``.
        """
        v = self.verified
        ref = self.reference
        apart = [c for c in self.components if c.verdict == "confirmed" and c.separation == "separated"]
        return {
            "confirmed_components": sum(c.cls == "stable" and c.verdict == "confirmed" for c in self.components)
            if v else None,
            "confirmed_islands": sum(c.cls == "stable" for c in apart) if v else None,
            "confirmed_holes": sum(c.cls == "unstable" for c in apart) if v else None,
            "joined": len(self.with_verdict("joined")) if v else None,
            "rejected": len(self.with_verdict("rejected")) if v else None,
            "undecided": len(self.with_verdict("undecided")) if v else None,
            "stable_components": self.n_stable_components,
            "islands": sum(c.cls == "stable" and c is not ref for c in self.components),
            "holes": sum(c.cls == "unstable" for c in self.components),
        }

    def summary(self) -> str:
        """One line, the verified picture first: confirmed components, islands and holes apart, then the fragments.

        Without verification it says that nothing was checked, then gives the surrogate's counts.
        Fragments are named by their rows in :meth:`table` (``#2``).
        """
        k = self.counts()
        seen = (f"{_count(k['stable_components'], 'stable component')}, {_count(k['islands'], 'island')}, "
                f"{_count(k['holes'], 'hole')}")
        if not self.verified:
            return f"summary: not checked with the solver; the surrogate shows {seen}"
        h = "default horizon" if self.horizon is None else f"horizon {self.horizon:g} s"
        apart = [c for c in self.components if c.verdict == "confirmed" and c.separation == "separated"]
        spacing = sorted({c.separation_h for c in apart if c.separation_h is not None})
        at = f" (separated at node spacing {', '.join(f'{v:.3g}' for v in spacing)})" if spacing else ""
        rows = {id(c): n + 1 for n, c in enumerate(self.components)}
        frag = []
        for verdict, what in (("joined", "joined to a neighbour on a finer grid"),
                              ("rejected", "rejected (surrogate errors)"), ("undecided", "undecided")):
            cs = self.with_verdict(verdict)
            if cs:
                frag.append(f"{len(cs)} {what} (#{', #'.join(str(rows[id(c)]) for c in cs)})")
        others = "the surrogate's other fragments: " + "; ".join(frag) if frag else "no other surrogate fragments"
        confirmed = _count(k["confirmed_components"], "stable component")
        return (f"summary: the solver ({self.kind}, {h}) confirms {confirmed}, "
                f"{_count(k['confirmed_islands'], 'island')} and {_count(k['confirmed_holes'], 'hole')} apart{at}; "
                f"{others}; the surrogate alone shows {seen}")

    def reference_note(self) -> str | None:
        """What "island" means on this slice when the equilibrium's projection lies in no stable component."""
        if self.equilibrium_projection is None or self.main is not None:
            return None
        return ("no stable component holds the equilibrium's projection, so none is the main one: an island "
                "here is any stable component apart from the largest, which is the reference")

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
            lines.append("equilibrium: unknown (no main component; the largest stable component is the reference)")
        elif self.main is not None:
            lines.append(f"equilibrium projection ({self.equilibrium_distance:.4g} from the slice): "
                         "in the main component")
        else:
            lines.append(f"equilibrium projection ({self.equilibrium_distance:.4g} from the slice): "
                         f"{self.reference_note()}")
        scale = np.maximum(np.abs(g.lower), np.abs(g.upper))

        def num(v, i):  # rounding noise of a symmetric slice prints as 0
            return f"{0.0 if abs(v) < 1e-12 * max(scale[i], 1.0) else v:.4g}"

        ref = self.reference
        head = (f"{'#':>3}  {'role':9}  {'class':8}  {'cells':>8}  {'volume':>10}  {'mean unc.':>9}  {'solver':>7}  "
                f"{'solver says':19}  centroid")
        lines += [head, "-" * len(head)]
        for n, c in enumerate(self.components[:max_rows]):
            solver = f"{c.n_agree}/{c.n_checked}" if c.confirmed is not None else "-"
            conf = _confirmation(c)
            unc = "n/a" if not np.isfinite(c.mean_uncertainty) else f"{c.mean_uncertainty:.3g}"
            cen = ", ".join(f"{nm}={num(v, i)}" for i, (nm, v) in enumerate(zip(self.names, c.centroid)))
            lines.append(
                f"{n + 1:>3}  {'reference' if c is ref and c.role == 'island' else c.role:9}  {c.cls:8}  "
                f"{c.n_cells:>8d}  {c.volume:>10.4g}  {unc:>9}  {solver:>7}  {conf:19}  {cen}"
            )
            box = ", ".join(
                f"{nm} in [{num(lo, i)}, {num(hi, i)}]"
                for i, (nm, lo, hi) in enumerate(zip(self.names, c.bbox_lower, c.bbox_upper))
            )
            lines.append(f"{'':>5}box: {box}")
        if len(self.components) > max_rows:
            lines.append(f"... and {len(self.components) - max_rows} more components")
        summary = self.summary()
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
            "counts": self.counts(),
            "verified": self.verified,
            "all_confirmed": self.all_confirmed,
            "kind": self.kind,
            "horizon": self.horizon,
            "fingerprint": self.fingerprint,
            "components": [c.to_dict() for c in self.components],
        }
        json.dumps(d)  # fail here, not in the caller's writer
        return d
