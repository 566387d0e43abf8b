"""Adaptive reverse-time seeding: place new backward runs where the boundary is covered thinly.

Every reverse-time run starts on the surface of the initial ellipsoid, i.e. at a unit vector
``s`` of the ellipsoid's own metric (:meth:`solvers.Ellipsoid.from_sphere`).  Neighbouring starts
whose end points (at reverse time T) lie far apart, or whose trajectories pass where the
classifier is unsure, bracket a stretch of boundary that the runs cover poorly; a new start goes
half-way between them on the sphere.  The boundary is then covered evenly where it matters,
not by brute force.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["SurfaceSeeds"]


class SurfaceSeeds:
    """The reverse-time runs made so far, indexed by their start on the unit sphere.

    Parameters
    ----------
    dim : int
    scale : array_like, shape (dim,)
        Length scale per coordinate (the domain widths) used to compare end points [coordinate units].
    """

    def __init__(self, dim: int, scale) -> None:
        self.dim = dim
        self.scale = np.asarray(scale, dtype=np.float64)
        self.s = np.zeros((0, dim))
        self.end = np.zeros((0, dim))
        self.unc = np.zeros(0)
        self.rep = np.zeros((0, dim))

    def __len__(self) -> int:
        return len(self.s)

    def add(self, s: np.ndarray, end: np.ndarray, unc: np.ndarray | None = None,
            rep: np.ndarray | None = None) -> None:
        """Record runs: start directions ``s`` (n, dim), end points (n, dim; NaN if none).

        ``rep`` (n, dim) is a point of each run where the classifier's uncertainty is read (NaN
        if none); ``unc`` an initial uncertainty per run (default 0).
        """
        self.s = np.vstack([self.s, s])
        self.end = np.vstack([self.end, end])
        self.unc = np.concatenate([self.unc, np.zeros(len(s)) if unc is None else unc])
        self.rep = np.vstack([self.rep, np.full((len(s), self.dim), np.nan) if rep is None else rep])

    def set_uncertainty(self, unc: np.ndarray) -> None:
        """Per-run classifier uncertainty along the trajectory (e.g. the mean over its samples)."""
        self.unc = np.asarray(unc, dtype=np.float64)

    def pair_scores(self, k: int = 4) -> tuple[np.ndarray, np.ndarray]:
        """Candidate pairs (each run with its ``k`` nearest starts) and their gap scores."""
        n = len(self.s)
        if n < 2:
            return np.zeros((0, 2), dtype=int), np.zeros(0)
        st = torch.as_tensor(self.s)
        d = torch.cdist(st, st)
        d.fill_diagonal_(float("inf"))
        kk = min(k, n - 1)
        nb = d.topk(kk, largest=False).indices.numpy()
        i = np.repeat(np.arange(n), kk)
        j = nb.reshape(-1)
        pairs = np.unique(np.sort(np.stack([i, j], 1), axis=1), axis=0)
        e = self.end / self.scale
        gap = np.linalg.norm(e[pairs[:, 0]] - e[pairs[:, 1]], axis=1)
        gap = np.where(np.isfinite(gap), gap, np.nanmax(np.where(np.isfinite(gap), gap, 0)) * 2 + 1)
        g = gap / (np.median(gap) + 1e-12)
        u = np.maximum(self.unc[pairs[:, 0]], self.unc[pairs[:, 1]])
        u = u / (u.max() + 1e-12) if u.max() > 0 else u
        return pairs, g + 2.0 * u

    def propose(self, n: int, k: int = 4, min_angle: float = 1e-3) -> np.ndarray:
        """``n`` new unit vectors half-way between the worst-covered neighbouring starts."""
        pairs, score = self.pair_scores(k)
        if n < 1 or len(pairs) == 0:
            return np.zeros((0, self.dim))
        order = np.argsort(-score)
        out = []
        taken = self.s
        for idx in order:
            a, b = self.s[pairs[idx, 0]], self.s[pairs[idx, 1]]
            m = a + b
            nm = np.linalg.norm(m)
            if nm < 1e-12:
                continue
            m = m / nm
            near = np.min(np.linalg.norm(taken - m, axis=1)) if len(taken) else np.inf
            if near < min_angle:
                continue
            out.append(m)
            taken = np.vstack([taken, m])
            if len(out) == n:
                break
        return np.asarray(out).reshape(-1, self.dim)
