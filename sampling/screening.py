"""The points a model's screen learns from and is calibrated on, and the call that fits it.

A screen (:mod:`surrogate.screen`) learns the model's answers on the plain point and answers for it
wherever held-out points show it sure.  Both sets here are answered by the model itself, without a
simulation, and are drawn where queries come: uniform points of the box, and points within the
band around the model's boundary, built as the test sets' band is (:func:`sampling.evaluation.band_test_set`,
the model's decision in place of the solver's), around crossings found from uniform seeds and
from the learner's training points, which crowd along the whole boundary.  The training set adds
the training points themselves and jittered copies of them.
"""

from __future__ import annotations

import numpy as np

from surrogate import StabilitySurrogate
from surrogate.screen import Screen

from .defaults import SCREEN_FIT
from .evaluation import BAND_WIDTH, band_test_set
from .pools import uniform_points

__all__ = ["add_screen", "screen_points", "SCREEN_POINTS"]

#: Held-out points that calibrate a screen, per kind (uniform, band from uniform seeds, band from
#: training points): the screen answers nowhere a stable point of these lies beyond its edge.
SCREEN_POINTS = 10_000


def screen_points(model: StabilitySurrogate, z_train: np.ndarray, rng: np.random.Generator,
                  n: int = SCREEN_POINTS, *, jitter: float = BAND_WIDTH) -> dict[str, np.ndarray]:
    """Points of each kind, answered by ``model`` itself: ``{"uniform", "band", "band_train", "train"}``.

    Parameters
    ----------
    model : StabilitySurrogate
        The fitted, calibrated model (its threshold decides the band's crossings).
    z_train : ndarray, shape (m, dim)
        The learner's training points [coordinate units]: seeds of the second band; with ``jitter``
        > 0 also ``"train"``, jittered copies of them (normal, ``jitter`` of each domain width).
    rng : numpy.random.Generator
    n : int
        Points of each kind.
    """
    lo, hi = model.lower_, model.upper_
    thr = model._threshold()

    def answer(z):
        return model.predict_proba(z, screen=False, out_of_domain="ignore") >= thr

    seeds = z_train[rng.choice(len(z_train), size=min(len(z_train), max(n, 2000)), replace=False)]
    out = {"uniform": uniform_points(lo, hi, n, rng)}
    for name, kw in (("band", {"n_seed": max(2 * n, 4000)}), ("band_train", {"seeds": seeds})):
        try:
            out[name] = band_test_set(answer, lo, hi, n, rng, **kw).z
        except ValueError:  # the seeds are of one class: no boundary to build a band on
            out[name] = np.zeros((0, lo.size))
    if jitter > 0:
        base = z_train[rng.integers(0, len(z_train), size=n)]
        out["train"] = np.clip(base + rng.normal(0.0, jitter, base.shape) * (hi - lo), lo, hi)
    return out


def add_screen(model: StabilitySurrogate, z_train: np.ndarray, seed: int, *, n_fit: int = SCREEN_FIT,
               n_cal: int = SCREEN_POINTS) -> Screen:
    """Fit ``model``'s screen on :func:`screen_points` (``n_fit`` of each kind, with the training points) and
    calibrate it on another draw (``n_cal`` of each kind but the jittered training points); see
    :meth:`surrogate.StabilitySurrogate.fit_screen`.

    Parameters
    ----------
    model : StabilitySurrogate
        Fitted, with its threshold and verification margin set (a later change of either drops the screen).
    z_train : ndarray, shape (m, dim)
        The points the model was trained on [coordinate units].
    seed : int
        Seed of the points drawn and of the screen's weights.
    n_fit, n_cal : int
        Training points of each kind (with the jittered training points as a fourth kind, and the
        training points themselves; default ``sampling.defaults.SCREEN_FIT``) and held-out ones.
    """
    z_train = np.asarray(z_train, dtype=np.float64)
    fit = screen_points(model, z_train, np.random.default_rng([seed, 20_000]), n_fit)
    cal = screen_points(model, z_train, np.random.default_rng([seed, 20_001]), n_cal, jitter=0.0)
    z_fit = np.vstack([z_train, *fit.values()])
    names = [k for k in cal if len(cal[k])]
    z_cal = np.vstack([cal[k] for k in names])
    kinds = np.repeat(names, [len(cal[k]) for k in names])
    return model.fit_screen(z_fit, z_cal, groups={k: kinds == k for k in names}, seed=seed)
