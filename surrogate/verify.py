"""Verified answers: the ensemble where it is sure, a labelling callable where it is not.

A query point is *unsure* when its P(stable) lies in the interval around the decision threshold
given by the margin ``(below, above)``: ``threshold - below < p < threshold + above``.  That is
where the ensemble's answer can flip, and where its errors sit (the boundary band).  The two
sides are separate because the two errors are: false unstables (stable points with
``p < threshold``) set ``below``, false stables (unstable points with ``p >= threshold``) set
``above``, and a conservative threshold above 0.5 moves the first further away without moving
the second.  Unsure points are labelled by ``label_fn(z) -> bool array`` (a solver labelling,
e.g. ``solvers.labeller``); the rest keep the ensemble's answer.  The surrogate imports no
solver: the caller hands the callable in (:meth:`StabilitySurrogate.predict` with
``verify=label_fn``, or ``verify=True`` with the ``label_fn`` given to
:meth:`StabilitySurrogate.load`).

:func:`verification_margin` chooses the margin on held-out labelled points: the narrowest
interval that leaves at most ``max_error`` of them wrong among the points answered by the
ensemble, then widened by a slack in log-odds: a sharp ensemble's rare errors sit at p = 0.9999 or
1e-4, where a slack of a fixed share of p would reach across a whole side.  A margin of 0 verifies
nothing; one above ``(threshold, 1 - threshold)`` verifies everything.  A single number is the
same margin on both sides.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .threshold import as_labels

__all__ = ["as_margin", "verification_margin", "unsure", "covers_everything", "verified_labels", "resolve_verifier"]


def as_margin(margin, name: str = "margin") -> tuple[float, float]:
    """The margin ``(below, above)`` [-] from a number (both sides) or a pair of numbers.

    Raises
    ------
    ValueError
        Unless ``margin`` is one or two finite numbers >= 0 (a bool is not a number here).
    """
    values = margin if isinstance(margin, (list, tuple, np.ndarray)) else [margin]
    if len(values) not in (1, 2) or not all(
            isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, (bool, np.bool_))
            and math.isfinite(float(v)) and float(v) >= 0.0 for v in values):
        raise ValueError(f"{name} must be a number >= 0 or a pair (below, above) of them, got {margin!r}")
    below, above = (float(values[0]), float(values[-1]))
    return below, above


def unsure(p: np.ndarray, threshold: float, margin) -> np.ndarray:
    """Bool mask of the points to verify: ``threshold - below < p < threshold + above``.

    Parameters
    ----------
    p : ndarray, shape (n,)
        P(stable) from the ensemble [-].
    threshold : float
        Decision threshold (stable where ``p >= threshold``) [-].
    margin : float or (float, float)
        Width of the unsure interval below and above the threshold [-], each ``>= 0``
        (:func:`as_margin`).
    """
    below, above = as_margin(margin)
    d = np.asarray(p, dtype=np.float64) - float(threshold)  # distances as verification_margin takes them
    return np.where(d < 0, -d < below, d < above)


def covers_everything(threshold: float, margin) -> bool:
    """Whether the unsure interval of ``margin`` around ``threshold`` [-] holds the whole of ``(0, 1)``: verified
    answers are then the solver's at every point whose P is not exactly 0 or 1."""
    below, above = as_margin(margin)
    return float(threshold) - below <= 0.0 and float(threshold) + above >= 1.0


def verification_margin(p, y, threshold: float = 0.5, max_error: float = 0.0005,
                        slack: float = 0.0) -> tuple[float, float]:
    """Narrowest margin ``(below, above)`` whose ensemble-answered points err on at most ``max_error`` of all points.

    The points outside the unsure interval (:func:`unsure`) keep the ensemble's answer and the
    others are verified (so they count as right).  Of the ``n`` points given, at most
    ``k = floor(max_error * n)`` may stay wrong; those are taken from the surest errors of each
    side, split between the sides so that the fewest of the given points fall in the interval.
    Each side's margin then lies just beyond the distance from the threshold of its surest
    error that must be verified (0 when a side needs none).

    Parameters
    ----------
    p : array_like, shape (n,)
        P(stable) of held-out points [-].
    y : array_like, shape (n,)
        Their solver labels (True / 1 = stable).
    threshold : float
        Decision threshold of the answers [-].
    max_error : float
        Allowed share of wrong answers among all ``n`` points, in ``[0, 1)`` [-].
    slack : float
        Widening of both sides, in log-odds [-]: each edge
        ``threshold -+ side`` moves by ``slack`` in ``log(p / (1 - p))`` away from the threshold
        (so by a factor ``exp(slack)`` in the odds).  A thousand held-out points do not show errors
        rarer than about one in a thousand, and fresh points have such errors a little further
        from the threshold, on either side.

    Returns
    -------
    (float, float)
        ``(below, above)`` [-]; with no slack, ``(0.0, 0.0)`` when the ensemble already meets the
        target (a held-out set without errors does not show that fresh points have none: the
        slack then still verifies the points next to the threshold).

    Warns
    -----
    UserWarning
        When the margin covers the whole of ``(0, 1)``: held-out errors as sure as P = 0 and 1 (or
        a threshold at an end) leave it no edge inside, and verified answers are the solver's at
        every point.
    """
    p = np.asarray(p, dtype=np.float64).reshape(-1)
    if p.size == 0 or not np.all(np.isfinite(p)):
        raise ValueError("p must be a non-empty array of finite probabilities")
    stable = as_labels(y, p.size)
    if not 0.0 <= float(max_error) < 1.0:
        raise ValueError(f"max_error must lie in [0, 1), got {max_error}")
    if not (0.0 <= float(slack) and math.isfinite(float(slack))):
        raise ValueError(f"slack must be a finite number >= 0 (log-odds), got {slack}")
    thr = float(threshold)
    called = p >= thr
    low = np.sort(thr - p[~called & stable])[::-1]  # false unstables' distances, surest first
    high = np.sort(p[called & ~stable] - thr)[::-1]  # false stables' distances (>= 0), surest first
    allowed = int(np.floor(float(max_error) * p.size))
    if low.size + high.size <= allowed:  # none needs verifying; fresh points may still err next to the threshold
        return _widen(thr, 0.0, 0.0, float(slack))

    def side(d: np.ndarray, left: int) -> float:  # just beyond the surest error not left wrong
        return float(np.nextafter(d[left], np.inf)) if d.size > left else 0.0

    best = None
    for a in range(min(allowed, low.size) + 1):  # a errors left below, the rest above
        m = (side(low, a), side(high, allowed - a))
        key = (int(unsure(p, thr, m).sum()), m[0] + m[1])
        if best is None or key < best[0]:
            best = (key, m)
    below, above = _widen(thr, *best[1], float(slack))
    if covers_everything(thr, (below, above)):  # the solver answers every query
        surest = ([f"a stable point at P = {thr - low[0]:.3g}"] if low.size else []) + (
            [f"an unstable one at P = {thr + high[0]:.3g}"] if high.size else [])
        warnings.warn(
            f"the verification margin covers every P in (0, 1) at threshold {thr:g}: {low.size + high.size} of "
            f"{p.size} held-out answers are wrong and at most {allowed} may stay so; the surest of them "
            f"({', '.join(surest)}) leave it no edge inside (0, 1), so verified answers are the solver's at every "
            f"point (more training, more held-out points or a larger max_error)", UserWarning, stacklevel=2)
    return below, above


def _widen(thr: float, below: float, above: float, slack: float) -> tuple[float, float]:
    """The margin whose edges lie ``slack`` further from the threshold in log-odds [-].

    An edge at or beyond 0 or 1 stays where it is (log-odds cannot move it); a side never shrinks.
    """
    from scipy.special import expit, logit  # here: scipy's import stays off every command's start
    if slack == 0.0:
        return below, above
    lo, hi = thr - below, thr + above
    new_lo = float(expit(logit(lo) - slack)) if 0.0 < lo < 1.0 else lo
    new_hi = float(expit(logit(hi) + slack)) if 0.0 < hi < 1.0 else hi
    return max(below, thr - new_lo), max(above, new_hi - thr)


def verified_labels(p: np.ndarray, z: np.ndarray, threshold: float, margin: float, label_fn) -> tuple[np.ndarray, np.ndarray]:
    """The ensemble's answers with the unsure points replaced by ``label_fn``'s.

    Parameters
    ----------
    p : ndarray, shape (n,)
        P(stable) of the query points [-].
    z : ndarray, shape (n, dim)
        The query points [coordinate units], as handed to ``label_fn``.
    threshold : float
        Decision threshold [-].
    margin : float or (float, float)
        Unsure interval below and above the threshold [-] (:func:`unsure`).
    label_fn : callable
        ``label_fn(z[k]) -> bool array (k,)``, called once on all unsure points.

    Returns
    -------
    (labels, verified) : tuple of ndarray of bool, shape (n,)
        The answers (True = stable) and which of them came from ``label_fn``.
    """
    labels = np.asarray(p) >= float(threshold)
    verified = unsure(p, threshold, margin)
    if verified.any():
        got = np.asarray(label_fn(z[verified]), dtype=bool).reshape(-1)
        if got.shape != (int(verified.sum()),):
            raise ValueError(f"label_fn returned {got.size} labels for {int(verified.sum())} points")
        labels[verified] = got
    return labels, verified


def resolve_verifier(verify, label_fn=None):
    """The labelling callable ``verify`` names: None for None/False, ``label_fn`` for True, else ``verify``.

    Raises
    ------
    ValueError
        For ``True`` without a ``label_fn``, or a ``verify`` that is neither callable nor a bool.
    """
    if verify is None or verify is False:
        return None
    if verify is True:
        if label_fn is None:
            raise ValueError("verify=True needs the label_fn given to the model's load(path, label_fn=...); "
                             "or pass verify=<labelling callable>")
        return label_fn
    if not callable(verify):
        raise ValueError(f"verify must be a labelling callable, True or None, got {type(verify).__name__}")
    return verify
