"""Verified answers: the ensemble where it is sure, a labelling callable where it is not.

A query point is *unsure* when its P(stable) lies within ``margin`` of the decision threshold,
``|p - threshold| < margin``: that is where the ensemble's answer can flip, and where its errors
sit (the boundary band).  Unsure points are labelled by ``label_fn(z) -> bool array`` (a solver
labelling, e.g. ``solvers.labeller``); the rest keep the ensemble's answer.  The surrogate
imports no solver: the caller hands the callable in (:meth:`StabilitySurrogate.predict` with
``verify=label_fn``, or ``verify=True`` with the ``label_fn`` given to
:meth:`StabilitySurrogate.load`).

:func:`verification_margin` chooses the margin on held-out labelled points: the smallest margin
that leaves at most ``max_error`` of them wrong among the points answered by the ensemble.  A
margin of 0 verifies nothing; a margin above ``max(threshold, 1 - threshold)`` verifies everything.
"""

from __future__ import annotations

import numpy as np

from .threshold import as_labels

__all__ = ["verification_margin", "unsure", "verified_labels", "resolve_verifier"]


def unsure(p: np.ndarray, threshold: float, margin: float) -> np.ndarray:
    """Bool mask of the points to verify: ``|p - threshold| < margin``.

    Parameters
    ----------
    p : ndarray, shape (n,)
        P(stable) from the ensemble [-].
    threshold : float
        Decision threshold (stable where ``p >= threshold``) [-].
    margin : float
        Half-width of the unsure interval around the threshold [-], ``>= 0``.
    """
    return np.abs(np.asarray(p, dtype=np.float64) - float(threshold)) < float(margin)


def verification_margin(p, y, threshold: float = 0.5, max_error: float = 0.0005, slack: float = 0.0) -> float:
    """Smallest margin whose ensemble-answered points err on at most ``max_error`` of all points.

    The points with ``|p - threshold| >= margin`` keep the ensemble's answer and the others are
    verified (so they count as right); the margin returned is the smallest one that leaves at
    most ``floor(max_error * n)`` wrong answers among the ``n`` points given.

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
        Added to that margin when it is positive [-]: a thousand held-out points do not show
        errors rarer than about one in a thousand, and fresh points have such errors a little
        further from the threshold.

    Returns
    -------
    float
        The margin [-] (0 when the ensemble already meets the target).
    """
    p = np.asarray(p, dtype=np.float64).reshape(-1)
    if p.size == 0 or not np.all(np.isfinite(p)):
        raise ValueError("p must be a non-empty array of finite probabilities")
    stable = as_labels(y, p.size)
    if not 0.0 <= float(max_error) < 1.0:
        raise ValueError(f"max_error must lie in [0, 1), got {max_error}")
    if not 0.0 <= float(slack) < 1.0:
        raise ValueError(f"slack must lie in [0, 1), got {slack}")
    wrong = (p >= float(threshold)) != stable
    allowed = int(np.floor(float(max_error) * p.size))
    d = np.sort(np.abs(p[wrong] - float(threshold)))[::-1]  # the wrong points, surest first
    if d.size <= allowed:
        return 0.0
    # verify every wrong point down to the (allowed + 1)-th surest: margin just above its distance
    return float(np.nextafter(d[allowed], np.inf)) + float(slack)


def verified_labels(p: np.ndarray, z: np.ndarray, threshold: float, margin: float, label_fn) -> tuple[np.ndarray, np.ndarray]:
    """The ensemble's answers with the unsure points replaced by ``label_fn``'s.

    Parameters
    ----------
    p : ndarray, shape (n,)
        P(stable) of the query points [-].
    z : ndarray, shape (n, dim)
        The query points [coordinate units], as handed to ``label_fn``.
    threshold, margin : float
        Decision threshold and unsure half-width [-] (:func:`unsure`).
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
            raise ValueError("verify=True needs the label_fn given to StabilitySurrogate.load(path, label_fn=...); "
                             "or pass verify=<labelling callable>")
        return label_fn
    if not callable(verify):
        raise ValueError(f"verify must be a labelling callable, True or None, got {type(verify).__name__}")
    return verify
