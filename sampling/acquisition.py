"""Acquisition: which candidates to label next, for both uncertainty and spread."""

from __future__ import annotations

import numpy as np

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
    zc = np.ascontiguousarray(z_scaled, dtype=np.float64)
    s = np.maximum(np.asarray(scores, dtype=np.float64), 0.0) + 1e-12
    d2 = np.full(m, np.inf)  # squared distance to the nearest pick or avoided point
    if avoid is not None and len(avoid):
        from scipy.spatial import cKDTree

        d2 = cKDTree(np.asarray(avoid, dtype=np.float64)).query(zc, k=1)[0] ** 2
    picks = np.empty(k, dtype=int)
    r2 = float(radius) ** 2
    gain = s * -np.expm1(-d2 / r2) if r2 > 0 else s.copy()
    # plain numpy on (m,) vectors, and only the gains a pick lowers are recomputed: one pick
    # costs a few microseconds per thousand candidates
    for j in range(k):
        i = int(np.argmax(gain))
        picks[j] = i
        diff = zc - zc[i]
        dn = np.einsum("ij,ij->i", diff, diff)
        closer = np.flatnonzero(dn < d2)
        d2[closer] = dn[closer]
        if r2 > 0:
            gain[closer] = s[closer] * -np.expm1(-d2[closer] / r2)
        gain[i] = -1.0
    return picks
