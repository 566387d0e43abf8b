"""The points a model's screen learns from and is calibrated on, and the call that fits it.

A screen (:mod:`surrogate.screen`) learns the model's answers on the plain point and answers for it
wherever held-out points show it sure.  Both sets here are answered by the model itself, without a
simulation, and are drawn where queries come: uniform points of the box, and points within the
band around the model's boundary, built as the test sets' band is (:func:`sampling.evaluation.band_test_set`,
the model's decision in place of the solver's), around crossings found from uniform seeds and
from the learner's training points, which crowd along the whole boundary, and, given the initial
region, from fresh reverse-time runs (:func:`sampling.evaluation.reverse_time_ends`: stable states
from the whole stable set, as the test sets' band takes them).  Where the stable set is a small
share of the box (0.4 % at d = 12) uniform seeds find few places of the boundary, and a screen
calibrated without that third band answered 2 of 2,000 points of a band around 500 reverse-time
ends otherwise than the model, which was sure of them (``roa train --case cases/five_strings.toml``,
``benchmarks/bench_query.py``).
The training set adds the training points themselves and jittered copies of them.
"""

from __future__ import annotations

import numpy as np
import torch

from surrogate import StabilitySurrogate
from surrogate.cascade import Cascade
from surrogate.screen import SCREEN_EPOCHS

from .defaults import SCREEN_AT, SCREEN_FIT, SCREEN_POINTS
from .evaluation import BAND_WIDTH, CANDIDATE_RTOL, band_test_set, reverse_time_ends
from .pools import uniform_points

__all__ = ["add_screen", "screen_points", "screen_steps", "SCREEN_POINTS", "SCREEN_ENDS"]

#: Most reverse-time runs (of the model's system, from its initial region) whose ends a screen's band
#: spreads around, per draw; a band of ``n`` points spreads around ``n // 4`` of them at most.
SCREEN_ENDS = 2000
#: Half-width of the ``"edge"`` kind's band [fraction of each domain width]: points all but on the
#: model's boundary, where queries that bisect towards it (a clearing time's refinement) land.  A
#: screen after 15 of the 20 look-ahead steps, calibrated without them, answered 13 of the 43,000
#: solver-labelled test points of ``roa train --case cases/three_strings.toml`` otherwise than the
#: model, most of them the test band's bisection points, within 2^-12 of a crossing; with it 7.
#: Only a cascade with such screens takes it: the seed plant's plain screen, calibrated on it too,
#: answered 86.9 % rather than 92.3 % of the uniform test points and 8.6 % rather than 17.6 % of the
#: band's, in 32 s rather than 19 s of the main job.
EDGE_WIDTH = BAND_WIDTH / 100


def screen_points(model: StabilitySurrogate, z_train: np.ndarray, rng: np.random.Generator,
                  n: int = SCREEN_POINTS, *, jitter: float = BAND_WIDTH, ellipsoid=None,
                  horizon: float | None = None, edge: bool = False) -> dict[str, np.ndarray]:
    """Points of each kind, answered by ``model`` itself: ``{"uniform", "band", "band_train", "band_reverse",
    "train"}``, and with ``edge`` also ``"edge"``.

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
    ellipsoid : solvers.Ellipsoid, optional
        The initial region of the model's labels; with ``horizon`` [s] (the TLRoA horizon) also
        ``"band_reverse"``: a band whose stable ends are those of ``min(n // 4, SCREEN_ENDS)`` fresh
        reverse-time runs of the model's system (:func:`sampling.evaluation.reverse_time_ends`, at
        :data:`~sampling.evaluation.CANDIDATE_RTOL`).
    edge : bool
        Also ``"edge"``: a band within :data:`EDGE_WIDTH` of the model's boundary, around the same
        reverse-time ends (else around crossings from uniform seeds), for screens along the look
        ahead (:func:`add_screen`).
    """
    lo, hi = model.lower_, model.upper_
    thr = model.decision_threshold

    def answer(z):
        return model.stable_proba(z, screen=False, out_of_domain="ignore") >= thr

    seeds = z_train[rng.choice(len(z_train), size=min(len(z_train), max(n, 2000)), replace=False)]
    out = {"uniform": uniform_points(lo, hi, n, rng)}
    kinds = [("band", {"n_seed": max(2 * n, 4000)}), ("band_train", {"seeds": seeds})]
    edge_kw = {"n_seed": max(2 * n, 4000), "width": EDGE_WIDTH}
    if ellipsoid is not None and horizon is not None:
        ends = reverse_time_ends(model.system, ellipsoid, float(horizon), max(1, min(n // 4, SCREEN_ENDS)), rng,
                                 rtol=CANDIDATE_RTOL)
        if len(ends):
            kinds.append(("band_reverse", {"n_seed": max(2 * n, 4000), "stable": ends, "crossings": len(ends)}))
            edge_kw.update(stable=ends, crossings=len(ends))
    if edge:
        kinds.append(("edge", edge_kw))
    for name, kw in kinds:
        try:
            out[name] = band_test_set(answer, lo, hi, n, rng, **kw).z
        except ValueError:  # the seeds are of one class: no boundary to build a band on
            out[name] = np.zeros((0, lo.size))
    if jitter > 0:
        base = z_train[rng.integers(0, len(z_train), size=n)]
        out["train"] = np.clip(base + rng.normal(0.0, jitter, base.shape) * (hi - lo), lo, hi)
    return out


def add_screen(model: StabilitySurrogate, z_train: np.ndarray, seed: int, *, n_fit: int = SCREEN_FIT,
               n_cal: int = SCREEN_POINTS, ellipsoid=None, horizon: float | None = None,
               at=SCREEN_AT, epochs: int = SCREEN_EPOCHS) -> Cascade:
    """Fit ``model``'s screens on :func:`screen_points` (``n_fit`` of each kind, with the training points) and
    calibrate them on another draw (``n_cal`` of each kind but the jittered training points); see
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
        Training points of each kind (with the jittered training points as one more kind, and the
        training points themselves; default ``sampling.defaults.SCREEN_FIT``) and held-out ones.
    ellipsoid, horizon
        The labels' initial region and TLRoA horizon [s]: both sets then also take a band around
        the ends of fresh reverse-time runs (:func:`screen_points`), other runs for each.
    at : sequence of float
        Where along the model's look ahead its screens read the points, as shares of its RK4 steps in
        ``[0, 1)`` (:func:`screen_steps`; default :data:`sampling.defaults.SCREEN_AT`); where one of
        them reads past the point itself, both sets also take the ``"edge"`` kind.
    epochs : int
        Each screen's training epochs (``surrogate.screen.SCREEN_EPOCHS``).
    """
    z_train = np.asarray(z_train, dtype=np.float64)
    steps = screen_steps(model, at)
    kinds_kw = {"ellipsoid": ellipsoid, "horizon": horizon, "edge": steps[-1] > 0}  # the edge for later screens
    fit = screen_points(model, z_train, np.random.default_rng([seed, 20_000]), n_fit, **kinds_kw)
    cal = screen_points(model, z_train, np.random.default_rng([seed, 20_001]), n_cal, jitter=0.0, **kinds_kw)
    z_fit = np.vstack([z_train, *fit.values()])
    names = [k for k in cal if len(cal[k])]
    z_cal = np.vstack([cal[k] for k in names])
    kinds = np.repeat(names, [len(cal[k]) for k in names])
    # nothing else runs while the screen trains: it takes the process's torch threads
    return model.fit_screen(z_fit, z_cal, steps=steps, groups={k: kinds == k for k in names},
                            seed=seed, threads=torch.get_num_threads(), epochs=int(epochs))


def screen_steps(model: StabilitySurrogate, at) -> list[int]:
    """The look-ahead steps of screens at the shares ``at`` of ``model``'s look ahead (each in ``[0, 1)``),
    distinct, those that round to its end left out; ``[0]`` for a model without a look ahead."""
    at = [float(a) for a in at]
    if not at or not all(0.0 <= a < 1.0 for a in at):
        raise ValueError(f"screen shares of the look ahead must lie in [0, 1), got {at!r}")
    if model.lookahead_ is None:
        return [0]
    total = int(model.system.lookahead_total_steps(*model.lookahead_))
    return sorted({s for s in (round(a * total) for a in at) if s < total})
