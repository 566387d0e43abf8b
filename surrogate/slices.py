"""Flat cuts through the domain box: hyperplane bases and grids in plane coordinates.

A slice is an affine subspace ``z = point + s @ basis`` of analysis coordinates ``z`` [system
units], with an orthonormal ``basis`` of shape ``(k, d)`` and *plane coordinates* ``s`` (shape
``(k,)``).  Two kinds are built here:

- :func:`slice_grid`: the hyperplane ``normal . z = intercept`` (``k = d - 1``), the cut the
  paper uses to look for islands and holes in a region of attraction (paper Sec. III-B, Fig. 6
  and 7: normal ``[1, 1, 1, 1]``, intercept 30 on the plant);
- :func:`plane_grid_2d`: the 2-D plane through a point spanned by two directions (``k = 2``),
  e.g. the usual "other states at their equilibrium values" slice on a coordinate pair.

Either is covered by a regular grid in plane coordinates whose extent is the exact bounding box
(in plane coordinates) of the slice's intersection with the domain box, found by small linear
programmes.  Grid nodes whose ``z`` lies outside the domain box are masked out: they are not in
the slice.  Plane coordinates carry the units of ``z`` (the basis is orthonormal in the
Euclidean metric of ``z``), so "slice units" are the units of ``z``: [rad], [rad/s] or a mix.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .domain import as_box, as_vector

__all__ = ["SliceGrid", "hyperplane_basis", "slice_grid", "plane_grid", "plane_grid_2d", "default_resolution",
           "plane_axis_labels", "MAX_SLICE_NODES"]

#: Default nodes per plane axis, by slice dimension (about 40k nodes in 2-D, 230k in 3-D).
_DEFAULT_RESOLUTION = {1: 2001, 2: 201, 3: 61, 4: 21}
_REL_TOL = 1e-9  # of the box width: nodes this close outside the box count as inside


def default_resolution(k: int) -> int:
    """Default number of grid nodes per axis of a ``k``-dimensional slice."""
    return _DEFAULT_RESOLUTION.get(int(k), 11)


def _unit_normal(normal, dim: int | None = None) -> tuple[np.ndarray, float]:
    n = as_vector(normal, "normal", dim)
    norm = float(np.linalg.norm(n))
    if not norm > 0:
        raise ValueError("normal must not be the zero vector: a hyperplane needs a direction")
    return n / norm, norm


def hyperplane_basis(normal, intercept: float = 0.0, anchor=None) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis of the hyperplane ``normal . z = intercept`` and a point on it.

    The basis comes from the Householder reflection that maps the unit normal onto the
    coordinate axis it is closest to, so it is deterministic and, for a normal along an axis,
    the remaining coordinate axes themselves (``normal = e3`` gives ``e1, e2``).

    Parameters
    ----------
    normal : array_like, shape (d,)
        Normal vector [1 / coordinate units]; any non-zero length.
    intercept : float
        Right-hand side of ``normal . z = intercept`` [normal units x coordinate units].
    anchor : array_like, shape (d,), optional
        The returned point is the point of the plane closest to ``anchor`` [coordinate units]
        (default: closest to the origin).

    Returns
    -------
    basis : numpy.ndarray, shape (d - 1, d)
        Orthonormal rows, each orthogonal to ``normal``.
    point : numpy.ndarray, shape (d,)
        A point on the plane [coordinate units].

    Raises
    ------
    ValueError
        For a zero, non-finite or one-entry normal, or a non-finite intercept or anchor.
    """
    n, norm = _unit_normal(normal)
    d = n.size
    if d < 2:
        raise ValueError("normal must have at least 2 entries: a hyperplane of a 1-D space is a point")
    c = float(intercept)
    if not np.isfinite(c):
        raise ValueError(f"intercept must be finite, got {intercept!r}")
    c /= norm
    k = int(np.argmax(np.abs(n)))
    v = n.copy()
    v[k] += 1.0 if n[k] >= 0 else -1.0  # |v|^2 >= 2: no cancellation
    H = np.eye(d) - 2.0 * np.outer(v, v) / (v @ v)  # H n = -sign(n_k) e_k; H symmetric orthogonal
    basis = np.delete(H, k, axis=0)
    if anchor is None:
        point = c * n
    else:
        a = as_vector(anchor, "anchor", d)
        point = a + (c - n @ a) * n
    return basis, point


@dataclass(frozen=True)
class SliceGrid:
    """A regular grid on a flat slice ``z = point + s @ basis`` of the domain box.

    Attributes
    ----------
    basis : numpy.ndarray, shape (k, d)
        Orthonormal rows spanning the slice.
    point : numpy.ndarray, shape (d,)
        Origin of the plane coordinates [coordinate units].
    axes : tuple of numpy.ndarray
        Node positions along each plane axis [slice units], ``k`` arrays.
    shape : tuple of int
        Grid shape ``(len(axes[0]), ..., len(axes[k-1]))``.
    z : numpy.ndarray, shape (prod(shape), d)
        Every node in analysis coordinates [coordinate units], C order (the last plane axis
        varies fastest); in-domain nodes are clipped onto the box against rounding.
    mask : numpy.ndarray of bool, shape ``shape``
        True where the node lies in the domain box ("in the slice").
    spacing : numpy.ndarray, shape (k,)
        Node spacing along each plane axis [slice units].
    cell_volume : float
        Volume of one cell, ``prod(spacing)`` [slice units ** k].
    lower, upper : numpy.ndarray, shape (d,)
        The domain box [coordinate units].
    normal : numpy.ndarray or None
        The hyperplane's normal as given (None for a plane spanned by directions).
    intercept : float or None
        The hyperplane's intercept as given.
    """

    basis: np.ndarray
    point: np.ndarray
    axes: tuple
    shape: tuple
    z: np.ndarray
    mask: np.ndarray
    spacing: np.ndarray
    cell_volume: float
    lower: np.ndarray
    upper: np.ndarray
    normal: np.ndarray | None = None
    intercept: float | None = None

    @property
    def ndim(self) -> int:
        """Slice dimension ``k``."""
        return len(self.shape)

    @property
    def dim(self) -> int:
        """Dimension ``d`` of the space the slice lives in."""
        return self.basis.shape[1]

    @property
    def n_in_domain(self) -> int:
        """Number of nodes inside the domain box."""
        return int(self.mask.sum())

    @property
    def z_in_domain(self) -> np.ndarray:
        """The in-domain nodes, shape ``(n_in_domain, d)`` [coordinate units]."""
        return self.z[self.mask.ravel()]

    def coords(self) -> np.ndarray:
        """Plane coordinates of every node, shape ``(prod(shape), k)`` [slice units]."""
        mesh = np.meshgrid(*self.axes, indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    def project(self, z) -> np.ndarray:
        """Plane coordinates ``s`` of the orthogonal projection of points ``z`` onto the slice."""
        zz = np.atleast_2d(np.asarray(z, dtype=np.float64))
        return (zz - self.point) @ self.basis.T

    def lift(self, s) -> np.ndarray:
        """Analysis coordinates of plane coordinates ``s`` (shape ``(n, k)``) [coordinate units]."""
        return self.point + np.atleast_2d(np.asarray(s, dtype=np.float64)) @ self.basis

    @property
    def offsets(self) -> np.ndarray:
        """``basis @ point``: add to plane coordinates to get ``basis_j . z`` (what
        :meth:`axis_labels` names), e.g. the coordinate itself for an axis along it."""
        return self.basis @ self.point

    def nearest_index(self, s) -> tuple[int, ...] | None:
        """Multi-index of the node nearest to plane coordinates ``s``; None outside the grid."""
        s = np.asarray(s, dtype=np.float64).reshape(-1)
        idx = []
        for j, ax in enumerate(self.axes):
            i = int(np.rint((s[j] - ax[0]) / self.spacing[j]))
            if i < 0 or i >= len(ax):
                return None
            idx.append(i)
        return tuple(idx)

    def axis_labels(self, names: Sequence[str], units: Sequence[str]) -> list[str]:
        """Labels of the plane axes, naming ``basis_j . z`` (plane coordinate plus :attr:`offsets`);
        see :func:`plane_axis_labels`."""
        return plane_axis_labels(self.basis, names, units)


def plane_axis_labels(basis, names: Sequence[str], units: Sequence[str]) -> list[str]:
    """Axis labels for the quantities ``basis_j . z`` of a slice.

    ``"x1 [rad]"`` for a row along a coordinate (``"-x1 [rad]"`` against it), else
    ``"s1 = 0.5 x1 +0.5 x2 ... [unit]"`` with the unit when all coordinates it mixes share one,
    else ``mixed``.

    Parameters
    ----------
    basis : array_like, shape (k, d)
        Rows spanning the slice.
    names, units : sequence of str
        Coordinate names and units, ``d`` each.
    """
    labels = []
    for j, b in enumerate(np.atleast_2d(np.asarray(basis, dtype=np.float64))):
        big = np.flatnonzero(np.abs(b) > 1e-12)
        if big.size == 1:
            i = int(big[0])
            sign = "" if b[i] > 0 else "-"
            labels.append(f"{sign}{names[i]} [{units[i]}]")
            continue
        us = {units[i] for i in big}
        unit = us.pop() if len(us) == 1 else "mixed"
        terms = " ".join(f"{b[i]:+.2g} {names[i]}" for i in big[:4]) + (" ..." if big.size > 4 else "")
        labels.append(f"s{j + 1} = {terms.lstrip('+')} [{unit}]")
    return labels


#: Most nodes of one slice grid (a 3-D slice at 215 nodes per axis; 2 GB at d = 4).
MAX_SLICE_NODES = 10_000_000


def _resolution(resolution, k: int) -> tuple[int, ...]:
    if resolution is None:
        return (default_resolution(k),) * k
    r = np.atleast_1d(np.asarray(resolution))
    if r.size == 1:
        r = np.repeat(r, k)
    if r.size != k:
        raise ValueError(f"resolution must be one integer or {k} (one per plane axis), got {r.size}")
    out = []
    for v in r.tolist():
        if isinstance(v, bool) or int(v) != v:
            raise ValueError(f"resolution must be an integer number of nodes per axis, got {v!r}")
        if v < 2:
            raise ValueError(f"resolution must be at least 2 nodes per axis, got {int(v)}")
        out.append(int(v))
    n = int(np.prod(out, dtype=np.float64))
    if n > MAX_SLICE_NODES:
        raise ValueError(f"resolution {' x '.join(map(str, out))} makes {n:.3g} slice nodes, more than "
                         f"{MAX_SLICE_NODES:,} (each holds a point, its probability and labels: "
                         f"{n * 8 * (k + 8) / 1e9:.3g} GB); ask for fewer nodes per axis")
    return tuple(out)


def _extent(basis: np.ndarray, point: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box, in plane coordinates, of ``{s : lo <= point + s @ basis <= hi}`` (LPs)."""
    from scipy.optimize import linprog  # here: scipy's import stays off every command's start
    k = basis.shape[0]
    A = np.vstack([basis.T, -basis.T])
    b = np.concatenate([hi - point, point - lo])
    smin, smax = np.empty(k), np.empty(k)
    for j in range(k):
        for sign, out in ((1.0, smin), (-1.0, smax)):
            c = np.zeros(k)
            c[j] = sign
            res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * k, method="highs")
            if res.status == 2:
                raise ValueError("the slice misses the domain box: no point of it lies inside")
            if res.status != 0:  # pragma: no cover - bounded feasible LPs do not fail
                raise ValueError(f"could not find the slice's extent in the domain box: {res.message}")
            out[j] = res.x[j]
    return smin, smax


def _grid(basis, point, lo, hi, resolution, bounds, normal=None, intercept=None) -> SliceGrid:
    k, d = basis.shape
    res = _resolution(resolution, k)
    width = hi - lo
    if bounds is None:
        smin, smax = _extent(basis, point, lo, hi)
        if np.any(smax - smin <= 1e-9 * float(np.linalg.norm(width))):
            raise ValueError(
                "the slice only touches the domain box (its intersection has no extent along some "
                "plane axis); move it inside the box"
            )
    else:
        try:
            smin, smax = (np.asarray(b, dtype=np.float64).reshape(-1) for b in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"bounds must be (lower, upper) in plane coordinates, {k} entries each") from None
        if smin.size != k or smax.size != k or not (np.all(np.isfinite(smin)) and np.all(np.isfinite(smax))):
            raise ValueError(f"bounds must be (lower, upper) in plane coordinates with {k} finite entries each")
        if np.any(smax <= smin):
            j = int(np.argmax(smax <= smin))
            raise ValueError(f"bounds: upper[{j}] = {smax[j]} must exceed lower[{j}] = {smin[j]}")
    axes = tuple(np.linspace(smin[j], smax[j], res[j]) for j in range(k))
    spacing = np.array([(smax[j] - smin[j]) / (res[j] - 1) for j in range(k)])
    mesh = np.meshgrid(*axes, indexing="ij")
    s = np.stack([m.ravel() for m in mesh], axis=1)
    z = point + s @ basis
    tol = _REL_TOL * width
    inside = np.all((z >= lo - tol) & (z <= hi + tol), axis=1)
    if not inside.any():
        raise ValueError("no grid node of the slice lies in the domain box; widen bounds or raise resolution")
    z[inside] = np.clip(z[inside], lo, hi)
    return SliceGrid(
        basis=basis, point=point, axes=axes, shape=tuple(res), z=z, mask=inside.reshape(res),
        spacing=spacing, cell_volume=float(np.prod(spacing)), lower=lo, upper=hi,
        normal=normal, intercept=intercept,
    )


def slice_grid(lower, upper, normal, intercept: float, resolution=None, bounds=None, *, anchor=None) -> SliceGrid:
    """A ``(d-1)``-dimensional grid on the hyperplane ``normal . z = intercept`` in the domain box.

    Parameters
    ----------
    lower, upper : array_like, shape (d,)
        The domain box [coordinate units].
    normal : array_like, shape (d,)
        Normal vector of the hyperplane; any non-zero length.
    intercept : float
        Right-hand side of ``normal . z = intercept``.
    resolution : int or sequence of int, optional
        Nodes per plane axis (at least 2); default :func:`default_resolution` of ``d - 1``.
    bounds : (array_like, array_like), optional
        ``(lower, upper)`` of the grid in plane coordinates [slice units], ``d - 1`` entries
        each; default the bounding box of the plane's intersection with the domain box.
    anchor : array_like, shape (d,), optional
        Plane coordinates are measured from the plane's point closest to ``anchor``
        [coordinate units]; default the centre of the box.

    Returns
    -------
    SliceGrid
        Nodes ``z`` satisfy ``normal . z = intercept`` (up to rounding); ``mask`` marks those in
        the box.

    Raises
    ------
    ValueError
        For a zero normal, a normal of the wrong length, a plane that misses the domain box or
        only touches it, ``resolution < 2`` or bad ``bounds``.
    """
    lo, hi = as_box(lower=lower, upper=upper)
    d = lo.size
    n, norm = _unit_normal(normal, d)
    c = float(intercept)
    if not np.isfinite(c):
        raise ValueError(f"intercept must be finite, got {intercept!r}")
    center, half = (lo + hi) / 2, (hi - lo) / 2
    raw = np.asarray(normal, dtype=np.float64).reshape(-1)
    reach = float(np.abs(raw) @ half)
    vmin, vmax = float(raw @ center) - reach, float(raw @ center) + reach
    if not vmin <= c <= vmax:
        raise ValueError(
            f"the plane normal . z = {c:g} misses the domain box: over the box, normal . z ranges "
            f"over [{vmin:.6g}, {vmax:.6g}]"
        )
    basis, point = hyperplane_basis(raw, c, anchor=center if anchor is None else anchor)
    return _grid(basis, point, lo, hi, resolution, bounds, normal=raw.copy(), intercept=c)


def _direction(v, d: int, name: str) -> np.ndarray:
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        if not 0 <= int(v) < d:
            raise ValueError(f"{name} = {v} is not a coordinate index in 0..{d - 1}")
        e = np.zeros(d)
        e[int(v)] = 1.0
        return e
    return as_vector(v, name, d)


def plane_grid(point, dirs, lower, upper, resolution=None, bounds=None) -> SliceGrid:
    """A k-D grid on the affine subspace through ``point`` spanned by ``dirs``.

    With coordinate axes as directions (``dirs=(0, 1, 2)``) and ``point`` the equilibrium this
    is the usual slice "other states at their equilibrium values", the only kind of slice that
    stays affordable at dimension 8 and more (a (d-1)-D grid does not); plane coordinates are
    then offsets of those coordinates from ``point``.

    Parameters
    ----------
    point : array_like, shape (d,)
        A point of the subspace, the origin of its coordinates [coordinate units].
    dirs : sequence of (int or array_like, shape (d,))
        k >= 1 spanning directions, each a coordinate index or a vector; orthonormalised in
        order (Gram-Schmidt), so the grid axes are orthonormal.
    lower, upper : array_like, shape (d,)
        The domain box [coordinate units].
    resolution : int or sequence of k int, optional
        Nodes per axis (at least 2); default :func:`default_resolution` of k.
    bounds : (array_like, array_like), optional
        ``(lower, upper)`` of the grid in subspace coordinates [coordinate units], k entries
        each; default the bounding box of the subspace's intersection with the domain box.

    Returns
    -------
    SliceGrid

    Raises
    ------
    ValueError
        For zero or linearly dependent directions, more directions than dimensions, wrong
        lengths, a subspace that misses the box, ``resolution < 2`` or bad ``bounds``.
    """
    lo, hi = as_box(lower=lower, upper=upper)
    d = lo.size
    dirs = list(dirs)
    if not 1 <= len(dirs) <= d:
        raise ValueError(f"dirs must hold 1 to {d} directions, got {len(dirs)}")
    p = as_vector(point, "point", d)
    basis: list[np.ndarray] = []
    for j, v in enumerate(dirs):
        a = _direction(v, d, f"dir{j + 1}")
        r = a - sum((a @ e) * e for e in basis) if basis else a
        n = float(np.linalg.norm(r))
        if j == 0 and not n > 0:
            raise ValueError("dir1 must not be the zero vector")
        if not n > 1e-9 * max(float(np.linalg.norm(a)), 1e-300):
            others = "dir1" if j == 1 else f"the span of dir1..dir{j}"
            raise ValueError(f"dir{j + 1} must not be zero or parallel to {others}: the directions must be independent")
        basis.append(r / n)
    return _grid(np.stack(basis), p, lo, hi, resolution, bounds)


def plane_grid_2d(point, dir1, dir2, lower, upper, resolution=None, bounds=None) -> SliceGrid:
    """A 2-D grid on the plane through ``point`` spanned by ``dir1`` and ``dir2``.

    :func:`plane_grid` with two directions; see there for the parameters.
    """
    lo, hi = as_box(lower=lower, upper=upper)
    if lo.size < 2:
        raise ValueError("a 2-D plane needs a space of at least 2 dimensions")
    return plane_grid(point, (dir1, dir2), lo, hi, resolution, bounds)
