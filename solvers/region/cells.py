"""The recurrence grid of attractor labels: the cells a run's tail visits, and attractors as sets of cells.

A grid of ``resolution`` cells per box width and coordinate (offset from the box's corner by
irrational fractions of a cell), a forcing's phase a further coordinate, periodic coordinates
wrapped; a cell is kept as a 64-bit hash key.  A run's visited cells are a row of sorted keys
padded with :data:`PAD`; an attractor's, a sorted array.  :func:`shares` says how much of each
run lies in each attractor; :func:`assign` and :func:`discover` grow attractors from the runs that
reach them (:mod:`solvers.region.attractors` says why).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..ode.system import ODESystem, period_shift, period_vector

__all__ = ["Grid", "PAD", "MAX_PIECES", "pad", "shares", "cells_of", "assign", "discover"]

#: The key that pads a run's row of visited cells (no cell has it).
PAD = np.iinfo(np.int64).max
#: At most this many pieces per segment between two samples of an autonomous run's path.
MAX_PIECES = 16

# odd 64-bit multipliers of the cells' hash, one per coordinate and one for the forcing's phase
_HASH = np.random.default_rng(20261224).integers(1, 2 ** 62, size=257, dtype=np.int64) * 2 + 1
# the grid's offset from the box's corner, in cells: irrational fractions, so that the points a system
# is posed around (its box's centre, whole numbers) lie inside cells, not on their faces
_OFFSET = np.mod(np.arange(1, 257) * (math.sqrt(5) - 1) / 2, 1.0)


class Grid:
    """The cells of tail samples: ``resolution`` per coordinate of the domain box, periodic ones wrapped,
    the forcing's phase a further coordinate; each cell as a 64-bit hash key."""

    def __init__(self, system: ODESystem, resolution: int) -> None:
        if system.dim + 1 > len(_HASH):
            raise ValueError(f"attractor cells are kept for systems of at most {len(_HASH) - 1} coordinates")
        self.lower, self.width = system.lower, system.upper - system.lower
        self.per = period_vector(system).numpy()
        self.resolution = resolution

    def units(self, z: np.ndarray) -> np.ndarray:
        """Points [coordinate units] in box widths from the box's lower corner, periodic ones wrapped into
        their first period there."""
        u = z - self.lower
        on = self.per > 0
        if on.any():
            u[..., on] = np.mod(u[..., on], self.per[on])
        return u / self.width

    def keys(self, u: np.ndarray, phase) -> np.ndarray:
        """The hash key of the cell of each point ``u`` [box widths from the lower corner] ``(..., dim)``,
        ``phase`` broadcasting; never :data:`PAD`."""
        c = np.floor(u * self.resolution + _OFFSET[:u.shape[-1]]).astype(np.int64)
        with np.errstate(over="ignore"):
            h = (c * _HASH[:u.shape[-1]]).sum(-1) + np.asarray(phase, dtype=np.int64) * _HASH[-1]
        h[h == PAD] -= 1
        return h

    def visited(self, tails: np.ndarray, phase: np.ndarray, path: bool, rows: int = 256) -> np.ndarray:
        """The distinct cells each tail ``(n, m, dim)`` visits, as sorted keys padded with :data:`PAD` ``(n, K)``.

        Those of its samples; with ``path`` (an autonomous system) those of the path between them too,
        the segments between samples cut into pieces shorter than a cell (at most :data:`MAX_PIECES`),
        so that runs on one orbit, sampled at other points of it, visit the same cells.
        """
        out = []
        for lo in range(0, len(tails), rows):
            u = self.units(np.nan_to_num(tails[lo:lo + rows]))
            if path and u.shape[1] > 1:
                h = self._path_keys(u)
            else:
                h = self.keys(u, phase)
            h.sort(axis=1)
            h[:, 1:][h[:, 1:] == h[:, :-1]] = PAD
            h.sort(axis=1)
            out.append(h)
        width = max(int((h != PAD).sum(1).max(initial=1)) for h in out)
        return np.concatenate([pad(h, width) for h in out])

    def _path_keys(self, u: np.ndarray) -> np.ndarray:
        """The keys of each row's path through its points ``u`` ``(n, m, dim)`` [box widths], each row cut
        into as many pieces a segment as its own largest step needs (so that a row's cells do not
        depend on the rows beside it), padded with :data:`PAD`."""
        per = self.per / self.width
        du = np.diff(u, axis=1)
        du -= period_shift(torch.as_tensor(du), torch.as_tensor(per)).numpy()
        need = np.clip(np.ceil(np.abs(du).max(axis=(1, 2), initial=0.0) * self.resolution), 1, MAX_PIECES)
        on = per > 0
        groups = []
        for pieces in np.unique(need).astype(int):
            sel = np.nonzero(need == pieces)[0]
            frac = np.arange(pieces) / pieces
            pts = u[sel, :-1, None, :] + frac[None, None, :, None] * du[sel, :, None, :]
            pts = np.concatenate([pts.reshape(len(sel), -1, u.shape[2]), u[sel, -1:]], axis=1)
            if on.any():
                pts[..., on] = np.mod(pts[..., on], per[on])
            groups.append((sel, self.keys(pts, 0)))
        width = max(h.shape[1] for _, h in groups)
        out = np.full((len(u), width), PAD, dtype=np.int64)
        for sel, h in groups:
            out[sel, :h.shape[1]] = h
        return out


def pad(keys: np.ndarray, width: int) -> np.ndarray:
    """Rows of sorted keys cut or padded with :data:`PAD` to ``width`` columns (PAD sorts last)."""
    if keys.shape[1] >= width:
        return keys[:, :width]
    return np.concatenate([keys, np.full((len(keys), width - keys.shape[1]), PAD, dtype=np.int64)], axis=1)


def shares(keys: np.ndarray, cells: list) -> np.ndarray:
    """``(n, len(cells))``: the share of each row's visited cells (``keys``, padded with :data:`PAD`) that lie
    in each attractor's sorted cells."""
    out = np.zeros((len(keys), len(cells)))
    valid = keys != PAD
    count = valid.sum(1).clip(min=1)
    for j, c in enumerate(cells):
        if len(c):
            pos = np.searchsorted(c, keys).clip(max=len(c) - 1)
            out[:, j] = ((c[pos] == keys) & valid).sum(1) / count
    return out


def cells_of(keys: np.ndarray) -> np.ndarray:
    """The sorted distinct cells of rows of keys (padding dropped)."""
    return np.unique(keys[keys != PAD])


def assign(keys: np.ndarray, rows: np.ndarray, cells: list, match: float):
    """Assign ``rows`` to the attractors whose sorted cells ``cells`` lists, growing them: a run with ``match``
    of its cells in one's joins it (the best one) and adds its cells, until no run joins.

    Returns each row's attractor (-1: none) and its share in that attractor's final cells; ``cells``
    is updated in place.
    """
    label, left = np.full(len(rows), -1, dtype=np.int64), np.arange(len(rows))
    while len(left) and cells:
        s = shares(keys[rows[left]], cells)
        best = s.argmax(1)
        ok = s[np.arange(len(left)), best] >= match
        if not ok.any():
            break
        label[left[ok]] = best[ok]
        for j in np.unique(best[ok]):
            cells[j] = np.union1d(cells[j], cells_of(keys[rows[left[ok & (best == j)]]]))
        left = left[~ok]
    share = np.zeros(len(rows))
    for j in np.unique(label[label >= 0]):
        on = label == j
        share[on] = shares(keys[rows[on]], [cells[j]])[:, 0]
    return label, share


def discover(keys: np.ndarray, rows: np.ndarray, match: float) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """Group the runs ``rows`` that reached no known attractor: [(first row, member rows, cells), ...], each
    group seeded by its first run's cells and grown as :func:`assign` grows them."""
    groups, left = [], np.asarray(rows)
    while len(left):
        cells = [cells_of(keys[left[0]])]
        label, _ = assign(keys, left, cells, match)
        members = label == 0
        members[0] = True
        groups.append((int(left[0]), left[members], cells[0]))
        left = left[~members]
    return groups
