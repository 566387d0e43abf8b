"""A new model from a labelled-data store, without simulating (``roa fit``)."""

from __future__ import annotations

import numpy as np

from solvers.ode.status import numerical
from solvers.region.labels import label_horizon as horizon_of
from surrogate import StabilitySurrogate

from .defaults import CONFIDENCE, MAX_FALSE_STABLE, defaults_for, resolve_auto
from .evaluation import error_rates
from .screening import add_screen
from .state import SOURCES
from .store import StoredLabels, StoreError, answers

__all__ = ["TRAINING_SOURCES", "fit_from_store", "label_rows"]

#: Sources whose rows are training data (validation, test and baseline rows are held out).
TRAINING_SOURCES = tuple(SOURCES)  # the learner's training sources


def label_rows(data: StoredLabels, kind: str, label_horizon: float) -> np.ndarray:
    """Rows that answer "does the flow enter A_ini within ``label_horizon`` [s]?" for ``kind``.

    A run's rows carry the horizon each was labelled at (forward ``roa`` runs 10 s, reverse runs
    the TLRoA horizon).  Entering within h implies entering within any longer horizon, and not
    entering within h implies not entering within any shorter one, so a stable row counts where
    its horizon is at most ``label_horizon`` and an unstable one where it is at least that.  A
    row whose run ended for a numerical reason (:data:`solvers.ode.status.NUMERICAL`) answers
    nothing.
    """
    return answers(data.kind, data.horizon, data.label, kind, label_horizon) & ~numerical(data.status)


def fit_from_store(data: StoredLabels, system, *, kind: str, horizon: float, label_horizon: float | None = None,
                   seed: int = 0,
                   hidden: tuple[int, ...] = (48, 48, 48), epochs: int = 150,
                   max_false_stable: float = MAX_FALSE_STABLE,
                   confidence: float | None = CONFIDENCE, lookahead="auto") -> tuple[StabilitySurrogate, dict]:
    """Train a surrogate on a run's training rows; calibrate and score it on its validation rows; give a
    look-ahead model its screen (:func:`sampling.screening.add_screen`).

    Parameters
    ----------
    data : StoredLabels
        A run's rows (:meth:`sampling.store.LabelStore.read`).
    system : ODESystem
        The system the rows were labelled with (its fingerprint checked by the caller).
    kind : {"tlroa", "roa"}
        The label kind to train on; rows of the other kind are left out.
    horizon : float
        The TLRoA horizon [s] (``roa train``'s ``--horizon``): the label horizon of ``tlroa``.
    label_horizon : float, optional
        Horizon of the labels to train on [s] (default: ``horizon`` for ``tlroa``,
        :data:`solvers.region.labels.ROA_HORIZON` for ``roa``); rows that do not answer it are left out
        (:func:`label_rows`).
    seed : int
        The model's seed (members' initialisation and bootstrap).
    hidden : tuple of int
        Hidden layer widths.
    epochs : int
        Training epochs.
    max_false_stable : float
        Target false-stable rate of the conservative threshold [-].
    confidence : float or None
        Probability that the target holds on fresh points (None: on the validation rows).
    lookahead : float, "auto" or None
        The model's look ahead [s] (``StabilitySurrogate``'s ``lookahead``); ``"auto"``: what
        ``roa train`` uses for the system (:func:`sampling.defaults.defaults_for`); None: none.

    Returns
    -------
    (StabilitySurrogate, dict)
        The fitted model and a summary (rows used, validation rates).
    """
    if label_horizon is None:
        label_horizon = horizon_of(kind, horizon)
    same = label_rows(data, kind, float(label_horizon))
    mine = StoredLabels(**{k: getattr(data, k)[same] for k in StoredLabels.__dataclass_fields__})
    train = mine.select(*TRAINING_SOURCES)
    if len(train) < 10 or train.label.all() or not train.label.any():
        raise StoreError(f"the store holds {len(train)} training labels of kind {kind} at horizon {label_horizon:g} s "
                         f"({int(train.label.sum())} stable): too few, or of one class only, to fit a model")
    lookahead = resolve_auto(lookahead, defaults_for(system)["lookahead"])
    model = StabilitySurrogate(system, hidden=tuple(hidden), seed=seed, epochs=int(epochs),
                               horizon=float(label_horizon), kind=kind, out_of_domain="ignore", lookahead=lookahead)
    model.fit(train.z, train.label)
    summary = {"training_rows": len(train), "stable": int(train.label.sum()), "seed": seed, "epochs": int(epochs)}
    val = mine.select("validation")
    if len(val) and val.label.any() and not val.label.all():
        cal = model.calibrate(val.z, val.label, max_false_stable=max_false_stable, confidence=confidence)
        summary["threshold"] = cal.to_dict()
        summary["validation"] = error_rates(model.predict(val.z, threshold=0.5, out_of_domain="ignore"), val.label)
        summary["validation_rows"] = len(val)
    if model.lookahead_ is not None:  # the first stage of its answers, as roa train gives its models
        summary["screen"] = add_screen(model, train.z, seed, n_fit=defaults_for(system)["screen_fit"]).record
    model.metadata_["fit_from_store"] = summary
    return model, summary
