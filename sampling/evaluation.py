"""Test sets labelled by the solver, and the accuracy figures the product is judged by.

* uniform: fresh uniform points of the domain;
* band: points within a thin band around the boundary, found by bisecting between nearby stable
  and unstable points and spreading points along each bracketing segment.  Where the stable set is
  a small share of the box (0.4 % at d = 12), uniform draws hold few stable points and a band on
  them alone spreads around a few dozen places of the boundary: :func:`reverse_time_ends` gives
  stable states from the whole stable set (fresh reverse-time runs), so that a band's crossings
  cover the boundary (``roa train``: :data:`BAND_CROSSINGS` of them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .pools import bisect_boundary, uniform_points

__all__ = ["TestSet", "uniform_test_set", "band_test_set", "reverse_time_ends", "farthest_per_run", "error_rates",
           "evaluate",
           "BAND_WIDTH", "BAND_CROSSINGS", "CANDIDATE_RTOL"]

#: Half-width of the boundary band as a fraction of each domain width [-].
BAND_WIDTH = 0.02
#: Distinct crossings ``roa train``'s validation and test bands spread around, each from a stable
#: state of its own (uniform draws and :func:`reverse_time_ends`); at most a twentieth of a run's
#: label budget (:func:`sampling.defaults.budget_settings`).
BAND_CROSSINGS = 1000
#: Relative tolerance of the reverse-time runs whose ends only seed the bands a model's screens are
#: distilled and calibrated on (:func:`sampling.screening.screen_points`): the model labels those
#: points, so a state needs no more than a candidate's resolution.  Against 1e-8, 1,000 runs end
#: less than 0.1 % of the box away, 2.0 times faster on the seed plant and at d = 12, 1.5 times on
#: the seed's post-fault plant (``benchmarks/bench_reverse_ends.py``); ``roa train --case seed
#: --system post-fault`` trains the same model and spends 31.5 s rather than 46.3 s on its screen.
#: The runs of the validation and test bands and of the acquisition pool keep 1e-8: their ends are
#: labelled by the solver and steer what the learner learns, and at 1e-6 the pool sent six runs of
#: ``roa train`` along other paths (four of them stopped a round earlier) that could not be told
#: from their run-to-run spread (``benchmarks/README.md``).
CANDIDATE_RTOL = 1e-6


@dataclass(frozen=True)
class TestSet:
    """Labelled points for evaluation.

    Attributes
    ----------
    z : ndarray, shape (n, dim)
    y : ndarray of bool, shape (n,)
    kind : str
        ``"uniform"`` or ``"band"``.
    labels_used : int
        Solver labels spent to build it.
    width : float
        Band half-width as a fraction of the scaled domain (0 for uniform) [-].
    crossings : int
        Bisected stable-unstable pairs the band's points spread around (0 for uniform): where the
        stable set is a small share of the box, few uniform seeds are stable and the band sees few
        places of the boundary.
    """

    z: np.ndarray
    y: np.ndarray
    kind: str
    labels_used: int
    width: float = 0.0
    crossings: int = 0


def uniform_test_set(label_fn, lower, upper, n: int, rng: np.random.Generator) -> TestSet:
    z = uniform_points(lower, upper, n, rng)
    return TestSet(z, np.asarray(label_fn(z), dtype=bool), "uniform", n)


def band_test_set(label_fn, lower, upper, n: int, rng: np.random.Generator, *, width: float = BAND_WIDTH,
                  steps: int = 12, n_seed: int | None = None, seeds: np.ndarray | None = None,
                  stable: np.ndarray | None = None, crossings: int | None = None) -> TestSet:
    """Points within ``width`` (fraction of each domain width) of the boundary.

    Uniform points (or the given ``seeds``) are labelled; stable points, among them and among
    ``stable`` (labelled too), are each paired with their nearest unstable seed (in scaled
    coordinates) and the segment bisected ``steps`` times; ``n`` points are then spread uniformly
    along the segments within ``+- width`` (scaled) of the bracketed crossing and labelled.

    Parameters
    ----------
    stable : ndarray, shape (m, dim), optional
        Candidate stable states beside the seeds' (:func:`reverse_time_ends`); those the label
        calls unstable are left out.
    crossings : int, optional
        How many stable points to bisect from, each a distinct one (at most as many as there are);
        default ``max(n // 4, 50)``.
    """
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    scale = hi - lo
    if seeds is None:
        n_seed = n_seed or max(4 * n, 2000)
        zs = uniform_points(lo, hi, n_seed, rng)
    else:
        zs = np.asarray(seeds, dtype=np.float64)
    ys = np.asarray(label_fn(zs), dtype=bool)
    used = len(zs)
    st, un = zs[ys], zs[~ys]
    if stable is not None and len(stable):
        sz = np.asarray(stable, dtype=np.float64)
        sy = np.asarray(label_fn(sz), dtype=bool)
        used += len(sz)
        st = np.concatenate([st, sz[sy]])
    if not len(st) or not len(un):
        raise ValueError("the seed points are all of one class: no boundary to build a band on")
    pairs = min(len(st), max(n // 4, 50) if crossings is None else int(crossings))
    pick = rng.choice(len(st), size=pairs, replace=False)
    a, b = bisect_boundary(label_fn, st[pick], un[_nearest((st[pick] - lo) / scale, (un - lo) / scale)], steps=steps)
    used += steps * pairs
    mid = 0.5 * (a + b)
    direc = (b - a) / scale
    direc /= np.linalg.norm(direc, axis=1, keepdims=True)
    which = rng.integers(0, pairs, size=n)
    t = rng.uniform(-width, width, size=n)
    z = np.clip(mid[which] + t[:, None] * direc[which] * scale, lo, hi)
    y = np.asarray(label_fn(z), dtype=bool)
    used += n
    return TestSet(z, y, "band", used, width, pairs)


def reverse_time_ends(system, ellipsoid, horizon: float, n: int, rng: np.random.Generator, *,
                      rtol: float = 1e-8, atol: float = 1e-8) -> np.ndarray:
    """Stable states from ``n`` fresh reverse-time runs of ``system``: of each run, its state in the domain box
    farthest back in reverse time.

    Each run starts on the surface of ``ellipsoid`` (points drawn with a seed from ``rng``, so no
    run of the training's) and runs backward for ``horizon`` [s]
    (:func:`solvers.reverse_time_tlroa`); every state it passes enters A_ini within the horizon, so
    the states come from the whole stable set, and the last one inside the box lies near its
    boundary (on it, where the run stays in the box).  At most ``n`` rows, one per run that has a
    state in the box.  ``rtol`` and ``atol`` are the runs' tolerances (:data:`CANDIDATE_RTOL` for the
    screens' bands).
    """
    import torch

    from solvers import reverse_time_tlroa

    res = reverse_time_tlroa(system, horizon, n_initial=int(n), ellipsoid=ellipsoid, n_samples=10,
                             seed=int(rng.integers(2**31 - 1)), rtol=rtol, atol=atol)
    pts = np.concatenate([res.interior, res.boundary])
    run = np.concatenate([res.interior_index, res.boundary_index])
    s = np.concatenate([res.interior_time, np.full(len(res.boundary), float(horizon))])
    if not len(pts):
        return np.zeros((0, system.dim))
    inside = system.in_domain(torch.as_tensor(pts)).numpy()
    return farthest_per_run(pts[inside], run[inside], s[inside])[1]


def farthest_per_run(points: np.ndarray, run: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of each reverse-time run, its row of largest reverse time ``s`` [s]: the runs that have rows, and those rows."""
    o = np.lexsort((s, run))  # by run, then by reverse time: each run's last row is its farthest
    last = np.r_[run[o][1:] != run[o][:-1], True] if len(o) else np.zeros(0, bool)
    return run[o][last], points[o][last]


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Index into ``b`` of each row of ``a``'s nearest row (Euclidean; a k-d tree, exact)."""
    from scipy.spatial import cKDTree

    return cKDTree(np.asarray(b, dtype=np.float64)).query(np.asarray(a, dtype=np.float64), k=1)[1]


def error_rates(pred: np.ndarray, y: np.ndarray) -> dict:
    """Accuracy and both error kinds: false-stable (unstable called stable) and false-unstable."""
    pred = np.asarray(pred, bool)
    y = np.asarray(y, bool)
    n_uns, n_st = int((~y).sum()), int(y.sum())
    return {
        "accuracy": float((pred == y).mean()) if len(y) else float("nan"),
        "false_stable_rate": float((pred & ~y).sum() / n_uns) if n_uns else 0.0,
        "false_unstable_rate": float((~pred & y).sum() / n_st) if n_st else 0.0,
        "n": int(len(y)),
    }


def evaluate(model, sets: dict) -> dict:
    """:func:`error_rates` of ``model`` at threshold 0.5 on each named test set (``{name: TestSet}``)."""
    return {name: error_rates(model.predict(ts.z, threshold=0.5, out_of_domain="ignore"), ts.y)
            for name, ts in sets.items()}
