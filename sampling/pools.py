"""Candidate points: quasi-random designs over the domain and points near the learned boundary."""

from __future__ import annotations

import numpy as np

from solvers import Box

__all__ = ["sobol_points", "uniform_points", "near_boundary", "bisect_boundary"]


def _box(lower, upper):
    box = Box(lower, upper)
    return box.lower, box.upper


def sobol_points(lower, upper, n: int, seed: int | np.random.Generator = 0) -> np.ndarray:
    """``n`` scrambled-Sobol points in the box ``[lower, upper]``, shape (n, dim)."""
    lo, hi = _box(lower, upper)
    if n < 1:
        return np.zeros((0, lo.size))
    from scipy.stats import qmc  # here, not at import: scipy.stats costs a command's start half a second

    eng = qmc.Sobol(d=lo.size, scramble=True, seed=seed)
    m = int(np.ceil(np.log2(n)))
    u = eng.random_base2(m)[:n]
    return lo + u * (hi - lo)


def uniform_points(lower, upper, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` independent uniform points in the box, shape (n, dim)."""
    lo, hi = _box(lower, upper)
    return rng.uniform(lo, hi, size=(n, lo.size))


def near_boundary(model, pool: np.ndarray, n: int, rng: np.random.Generator, *, spread: float = 0.02,
                  lower=None, upper=None) -> np.ndarray:
    """Jittered copies of the pool points the model places closest to its decision boundary.

    Parameters
    ----------
    model : StabilitySurrogate
    pool : ndarray, shape (m, dim)
    n : int
        Points to return.
    rng : numpy.random.Generator
    spread : float
        Jitter standard deviation as a fraction of each domain width [-].
    lower, upper : array_like, optional
        Box to clip to (default the model's domain).
    """
    if n < 1 or len(pool) == 0:
        return np.zeros((0, pool.shape[1]))
    lo = np.asarray(model.lower_ if lower is None else lower)
    hi = np.asarray(model.upper_ if upper is None else upper)
    p = model.stable_proba(pool, out_of_domain="ignore")
    closeness = -np.abs(p - 0.5)
    k = min(len(pool), max(n // 4, 1))
    centres = pool[np.argpartition(-closeness, k - 1)[:k]]
    pick = centres[rng.integers(0, k, size=n)]
    jitter = rng.normal(0.0, spread, size=pick.shape) * (hi - lo)
    return np.clip(pick + jitter, lo, hi)


def bisect_boundary(label_fn, z_stable: np.ndarray, z_unstable: np.ndarray, steps: int = 10):
    """Bisect segments between stable and unstable points down to ``2**-steps`` of their length.

    Parameters
    ----------
    label_fn : callable
        ``label_fn(z) -> bool array`` (True = stable), e.g. ``lambda z: solvers.label(system, z)``.
    z_stable, z_unstable : ndarray, shape (m, dim)
        Paired end points with known labels.
    steps : int
        Bisection steps (each costs one label per pair).

    Returns
    -------
    (a, b) : ndarrays, shape (m, dim)
        Final brackets: ``a`` labelled stable, ``b`` unstable.
    """
    a = np.array(z_stable, dtype=np.float64)
    b = np.array(z_unstable, dtype=np.float64)
    for _ in range(steps):
        mid = 0.5 * (a + b)
        ok = np.asarray(label_fn(mid), dtype=bool)
        a[ok] = mid[ok]
        b[~ok] = mid[~ok]
    return a, b
