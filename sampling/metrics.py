"""A trained model's test metrics against fresh solver labels, and the bound on its false-stable rate
(the figures of a run are :mod:`sampling.plots`)."""

from __future__ import annotations

import numpy as np

from surrogate.threshold import clopper_pearson_upper
from surrogate.verify import as_margin

from .evaluation import BAND_WIDTH, band_test_set, error_rates, uniform_test_set

__all__ = ["test_metrics", "false_stable_bound"]


def test_metrics(model, label_fn, lower, upper, rng: np.random.Generator, *, n_uniform: int = 20000,
                 n_band: int = 2000, band_width: float = BAND_WIDTH, stable: np.ndarray | None = None,
                 crossings: int | None = None) -> dict:
    """Accuracy and both error kinds on fresh uniform and band points labelled by the solver.

    Reported at threshold 0.5 and, when the model is calibrated, at its conservative threshold;
    each entry also carries ``false_stable_upper_95``, the one-sided 95 % Clopper-Pearson upper
    bound of the false-stable rate from these held-out labels (:func:`false_stable_bound`).  With
    a verification margin (``model.verify_margin_``), ``verified`` gives the same figures for the
    verified answers (the solver's label where the ensemble is unsure; these points' labels come
    from the same labelling) and the fraction sent to the solver.  ``stable`` and ``crossings``
    build the band as :func:`sampling.evaluation.band_test_set` does (stable states beside the
    uniform seeds', distinct crossings); each set records its ``crossings``.
    """
    sets = {
        "uniform": uniform_test_set(label_fn, lower, upper, n_uniform, rng),
        "band": band_test_set(label_fn, lower, upper, n_band, rng, width=band_width, stable=stable,
                              crossings=crossings),
    }
    out = {"band_width": band_width}
    for name, ts in sets.items():
        p = model.stable_proba(ts.z, out_of_domain="ignore", screen=False)  # the model's own P everywhere
        out[name] = {"at_0.5": false_stable_bound(p >= 0.5, ts.y), "labels_used": ts.labels_used,
                     "crossings": ts.crossings}
        got = model.answer(ts.z, out_of_domain="ignore")  # the answers a query gets (the screen's where sure)
        if getattr(model, "threshold_", None) is not None:
            out[name]["at_threshold"] = false_stable_bound(got.stable, ts.y)
            out[name]["threshold"] = float(model.threshold_)
        if getattr(model, "screen_", None) is not None:
            out[name]["screened"] = float(got.counts()["screen"] / len(ts.y))
        margin = getattr(model, "verify_margin_", None)
        if margin is not None:  # the verified answers: the solver's label (these labels) where unsure
            pred, sent = model.predict(ts.z, out_of_domain="ignore", verify=_known_labels(ts), return_verified=True)
            out[name]["verified"] = {**false_stable_bound(pred, ts.y), "fraction_verified": float(sent.mean()),
                                     "margin": list(as_margin(margin))}
    return out


def _known_labels(ts):
    """A labelling callable that answers the test set's own points with their solver labels (no new runs)."""
    known = {row.tobytes(): bool(y) for row, y in zip(np.ascontiguousarray(ts.z, dtype=np.float64), ts.y)}
    return lambda z: np.array([known[row.tobytes()] for row in np.ascontiguousarray(z, dtype=np.float64)], bool)


def false_stable_bound(pred: np.ndarray, y: np.ndarray) -> dict:
    """:func:`error_rates` plus the counts and the 95 % Clopper-Pearson upper bound of the false-stable rate.

    Parameters
    ----------
    pred, y : ndarray of bool, shape (n,)
        Predicted and solver labels of held-out points (True = stable).

    Returns
    -------
    dict
        ``error_rates`` entries, ``n_unstable``, ``n_false_stable`` and
        ``false_stable_upper_95`` (NaN when there is no unstable point).
    """
    out = error_rates(pred, y)
    pred, y = np.asarray(pred, bool), np.asarray(y, bool)
    n_u, k = int((~y).sum()), int((pred & ~y).sum())
    out["n_unstable"], out["n_false_stable"] = n_u, k
    out["false_stable_upper_95"] = clopper_pearson_upper(k, n_u, 0.95) if n_u else float("nan")
    return out
