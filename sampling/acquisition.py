"""Acquisition: which candidates to label next, for both uncertainty and spread."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["acquisition_scores", "select_diverse"]


def acquisition_scores(model, z: np.ndarray, kind: str = "entropy") -> np.ndarray:
    """Uncertainty of the ensemble at each candidate (higher = more worth labelling).

    Parameters
    ----------
    model : StabilitySurrogate
    z : ndarray, shape (m, dim)
    kind : {"entropy", "mutual_information", "std"}
        ``entropy`` of the mean prediction (total uncertainty, largest on the learned boundary),
        ``mutual_information`` (disagreement between members), or the members' ``std``.
    """
    return np.asarray(model.uncertainty(z, kind=kind, out_of_domain="ignore"), dtype=np.float64)


def select_diverse(z_scaled: np.ndarray, scores: np.ndarray, k: int, radius: float,
                   avoid: np.ndarray | None = None) -> np.ndarray:
    """Greedy batch: high score, spread out (a soft exclusion of ``radius`` around each pick).

    Each step takes the candidate maximising ``score * (1 - exp(-(d / radius)^2))``, with ``d`` the
    distance to the nearest point already picked or in ``avoid``: near-duplicates of a pick lose
    most of their score (a point at ``radius / 3`` keeps 10 %), so the batch spreads along the
    uncertain region instead of clumping.  The exclusion is soft: a much higher score can still
    win close to a pick.

    Parameters
    ----------
    z_scaled : ndarray, shape (m, dim)
        Candidates in scaled coordinates (e.g. the domain mapped to [-1, 1]).
    scores : ndarray, shape (m,)
    k : int
        Batch size.
    radius : float
        Exclusion length in scaled units.
    avoid : ndarray, shape (a, dim), optional
        Points already labelled, kept at a distance too.

    Returns
    -------
    ndarray of int
        Indices into the candidates, in pick order.
    """
    m = len(z_scaled)
    k = min(int(k), m)
    if k <= 0:
        return np.zeros(0, dtype=int)
    zc = torch.as_tensor(z_scaled, dtype=torch.float32)
    s = torch.as_tensor(scores, dtype=torch.float32).clamp_min(0) + 1e-12
    dmin = torch.full((m,), float("inf"))
    if avoid is not None and len(avoid):
        av = torch.as_tensor(avoid, dtype=torch.float32)
        for start in range(0, len(av), 4096):
            dmin = torch.minimum(dmin, torch.cdist(zc, av[start:start + 4096]).min(1).values)
    picks = []
    r2 = float(radius) ** 2
    for _ in range(k):
        gain = s * (1 - torch.exp(-dmin.square() / r2)) if r2 > 0 else s.clone()
        if picks:
            gain[torch.as_tensor(picks)] = -1.0
        i = int(torch.argmax(gain))
        picks.append(i)
        dmin = torch.minimum(dmin, (zc - zc[i]).norm(dim=1))
    return np.asarray(picks, dtype=int)
