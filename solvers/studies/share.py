"""The stable share of each plant's domain: Monte-Carlo labels of many plants in one batched run.

For each plant, ``n`` points drawn uniformly from its domain box are labelled by forward
simulation (:func:`~solvers.region.labels.label_details`, ``tlroa`` within the case's horizon, or
``roa``); the share of stable points estimates the fraction of the box inside the (time-limited)
region of attraction, with the binomial standard error ``sqrt(p (1 - p) / n)``.  Plants of one
structure are labelled together as one :class:`~solvers.plant.family.PlantFamily`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from ..ode.checks import positive_int
from ..plant.family import PlantFamily, family_key, group_by_family
from ..plant.model import PlantSystem
from ..region.ellipsoid import lyapunov_ellipsoid
from ..region.labels import KINDS, label_details, label_horizon

__all__ = ["stable_shares", "MAX_SHARE_LABELS"]

#: Most labels of one call (points per plant times plants).
MAX_SHARE_LABELS = 20_000_000


def stable_shares(systems: Sequence[PlantSystem], n: int, *, kind: str = "tlroa", seed: int = 0, executor=None,
                  progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Stable share of every plant's domain box and its standard error (Monte-Carlo, ``n`` points each).

    Parameters
    ----------
    systems : sequence of PlantSystem
    n : int
        Uniform points per plant.
    kind : {"tlroa", "roa"}
        The label: enters the initial region within the case's horizon (``tlroa``) or within 10 s
        (``roa``).
    seed : int
        Seed of the points (plant ``k`` draws from ``default_rng([seed, k])``).
    executor, progress
        As :func:`~solvers.region.labels.label_details`.

    Returns
    -------
    share, standard_error : ndarray, shape (len(systems),)
    """
    n = positive_int("n", n)
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    systems = list(systems)
    if n * len(systems) > MAX_SHARE_LABELS:
        raise ValueError(f"{n:,} points for each of {len(systems):,} plants is {n * len(systems):,} labels, more than "
                         f"{MAX_SHARE_LABELS:,}: take fewer points")
    share = np.full(len(systems), np.nan)
    horizons = [label_horizon(kind, float(m.case.horizon)) for m in systems]
    for idx in group_by_family((family_key(m), T) for m, T in zip(systems, horizons)):
        members = [systems[k] for k in idx]
        fam = PlantFamily(members)
        ell = fam.ellipsoid([lyapunov_ellipsoid(m, level=m.case.level) for m in members])
        z = np.concatenate([np.random.default_rng([seed, k]).uniform(m.lower, m.upper, (n, m.dim))
                            for k, m in zip(idx, members)])
        pts = fam.points(torch.as_tensor(z), torch.arange(len(members)).repeat_interleave(n))
        r = label_details(fam, pts, horizons[idx[0]], kind, ellipsoid=ell, executor=executor, progress=progress)
        # a label whose run ended numerically is no evidence either way: the share of the decided ones
        y, ok = r.labels.reshape(len(members), n), r.decided.reshape(len(members), n)
        share[idx] = (y & ok).sum(axis=1) / np.maximum(ok.sum(axis=1), 1)
    return share, np.sqrt(share * (1 - share) / n)
