"""Batched bracketing of the changes of outcome along sequences of clearing times.

Each pass puts ``points_per_pass`` clearing times inside every bracket still wider than ``tol``
and evaluates them together: a 10 ms grid reaches 0.1 ms in two passes.  Many sequences (the
operating points of a study) are refined in the same passes, each exactly as it would be alone.
"""

from __future__ import annotations

import numpy as np

from ..ode.checks import positive_int

__all__ = ["refine_edges", "refine_edges_many", "pass_points", "wider_than"]


def pass_points(t: np.ndarray, brackets: np.ndarray, points_per_pass: int) -> np.ndarray:
    """The times a refinement pass puts inside the brackets ``(t[k], t[k + 1])``, ``k`` in ``brackets``:
    ``points_per_pass`` equally spaced in each, bracket by bracket (the one rule; an estimate that
    classifies a pass ahead of it places them alike, :func:`sampling.cct.estimate_cct`)."""
    frac = np.arange(1, points_per_pass + 1) / (points_per_pass + 1)
    return (t[brackets, None] + (t[brackets + 1] - t[brackets])[:, None] * frac[None, :]).reshape(-1)


def wider_than(t: np.ndarray, tol: float) -> np.ndarray:
    """Which brackets of the sorted times ``t`` are still wider than ``tol`` (bool, ``len(t) - 1``)."""
    return np.diff(t) > tol * (1 + 1e-9)


def refine_edges(evaluate, t: np.ndarray, y: np.ndarray, tol: float, points_per_pass: int = 9,
                 max_passes: int = 30) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Batched bracketing of every change of outcome in a sorted sequence of clearing times.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(tc array) -> bool array``, called once per pass with all new clearing times.
    t, y : ndarray
        Sorted clearing times [s] and their outcomes.
    tol : float
        Width below which a bracket is done [s].
    points_per_pass : int
        New points per bracket and pass.

    Returns
    -------
    t, y : ndarray
        All evaluated points, sorted.
    n_points, n_passes : int
        Points evaluated here, passes made.
    """
    ((t, y, n_points),), n_passes = refine_edges_many(lambda new: [evaluate(new[0])], [t], [y], tol, points_per_pass,
                                                      max_passes)
    return t, y, n_points, n_passes


def refine_edges_many(evaluate, ts, ys, tol: float, points_per_pass: int = 9,
                      max_passes: int = 30) -> tuple[list[tuple[np.ndarray, np.ndarray, int]], int]:
    """:func:`refine_edges` of many sequences at once: each pass evaluates every sequence's new points together.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(list of tc arrays) -> list of bool arrays``, one entry per sequence (empty where a
        sequence has no open bracket), called once per pass.
    ts, ys : sequences of ndarray
        Each sequence's sorted clearing times [s] and outcomes.
    tol, points_per_pass, max_passes
        As :func:`refine_edges`; each sequence is refined exactly as it would be alone.

    Returns
    -------
    list of (t, y, n_points)
        Per sequence: every evaluated point sorted, and the points evaluated here.
    n_passes : int
    """
    points_per_pass = positive_int("points_per_pass", points_per_pass)
    seqs = [[np.asarray(t, float), np.asarray(y, bool), 0] for t, y in zip(ts, ys)]
    n_passes = 0
    for _ in range(max_passes):
        news = []
        for t, y, _n in seqs:
            change = np.nonzero((y[1:] != y[:-1]) & wider_than(t, tol))[0]
            news.append(pass_points(t, change, points_per_pass))
        if not any(len(new) for new in news):
            break
        got = evaluate(news)
        n_passes += 1
        for seq, new, yn in zip(seqs, news, got):
            if not len(new):
                continue
            t = np.concatenate([seq[0], new])
            y = np.concatenate([seq[1], np.asarray(yn, bool)])
            o = np.argsort(t, kind="stable")
            seq[0], seq[1], seq[2] = t[o], y[o], seq[2] + len(new)
    return [tuple(seq) for seq in seqs], n_passes
