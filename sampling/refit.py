"""A new model from a labelled-data store, without simulating (``roa fit``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers import lyapunov_ellipsoid, resolve_case
from solvers.ode.status import numerical
from solvers.region.labels import KINDS
from solvers.region.labels import label_horizon as horizon_of
from surrogate import StabilitySurrogate

from .defaults import CONFIDENCE, MAX_FALSE_STABLE, budget_settings, defaults_for, resolve_auto
from .evaluation import error_rates
from .screening import add_screen
from .state import SOURCES
from .store import LabelStore, StoredLabels, StoreError, answers
from .systems import SYSTEMS, system_for_case

__all__ = ["TRAINING_SOURCES", "fit_from_store", "label_rows", "StoreRun", "open_store_run"]

#: Sources whose rows are training data (validation, test and baseline rows are held out).
TRAINING_SOURCES = tuple(SOURCES)  # the learner's training sources


@dataclass(frozen=True)
class StoreRun:
    """A stored run with the system its rows were labelled with (rebuilt, its fingerprint checked).

    Attributes
    ----------
    store : LabelStore
        The run, open for reading.
    name : str
    case : PlantCase
    system_name : str
        Which system of the case (:data:`solvers.SYSTEMS`).
    system : PlantSystem
    ellipsoid : Ellipsoid
        The initial region of its labels (the case's level, as ``roa train`` labels).
    kind : str
        The run's label kind (:data:`solvers.region.labels.KINDS`).
    horizon : float
        Its TLRoA horizon [s].
    """

    store: LabelStore
    name: str
    case: object
    system_name: str
    system: object
    ellipsoid: object
    kind: str
    horizon: float


def open_store_run(path, run: str | None = None, case: str | None = None) -> StoreRun:
    """The run ``run`` of the store at ``path`` (default its only run) with its system.

    Parameters
    ----------
    path : path
        A labelled-data store (:class:`sampling.store.LabelStore`).
    run : str, optional
        The run's name; needed where the store holds several.
    case : str, optional
        ``"seed"`` or a case TOML (default the case the run records).

    Raises
    ------
    ValueError
        Where the run is not named but the store holds several (or none), where it records an
        unknown system or label kind, or where the case gives another fingerprint than the run's.
    """
    runs = LabelStore.runs(path)
    if run is None:
        if len(runs) != 1:
            raise ValueError(f"store {path} holds {len(runs)} runs ({', '.join(runs) or 'none'}); name one with --run")
        run = runs[0]
    st = LabelStore(path, run, mode="r")
    attrs = st.attrs
    plant_case = resolve_case(case if case is not None else attrs.get("case", "seed"))
    which = attrs.get("system", "pre-fault")
    if which not in SYSTEMS:
        raise ValueError(f"store run {run!r} records system {which!r}, not one of {SYSTEMS}")
    system, ellipsoid = system_for_case(plant_case, which)
    if system.fingerprint != attrs.get("fingerprint"):
        raise ValueError(f"case {plant_case.name!r} ({which}) has fingerprint {system.fingerprint}, the store's run "
                         f"{run!r} {attrs.get('fingerprint')}: pass the case it was labelled with (--case)")
    kind = attrs.get("kind", "tlroa")
    if kind not in KINDS:
        raise ValueError(f"store run {run!r} records label kind {kind!r}, not one of {KINDS}")
    return StoreRun(st, run, plant_case, which, system, ellipsoid, kind, float(attrs.get("horizon", plant_case.horizon)))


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
                   confidence: float | None = CONFIDENCE, lookahead="auto",
                   ellipsoid=None) -> tuple[StabilitySurrogate, dict]:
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
    ellipsoid : Ellipsoid, optional
        The initial region the rows were labelled with (:attr:`StoreRun.ellipsoid`; default
        ``lyapunov_ellipsoid(system)``): a look-ahead model's screen takes a band around the ends
        of fresh reverse-time runs from it.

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
    auto = defaults_for(system)
    lookahead = resolve_auto(lookahead, auto["lookahead"])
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
        sizes = budget_settings(auto, len(train))
        summary["screen"] = add_screen(model, train.z, seed, n_fit=sizes["screen_fit"], n_cal=sizes["screen_cal"],
                                       at=sizes["screen_at"], epochs=sizes["screen_epochs"], horizon=horizon,
                                       ellipsoid=lyapunov_ellipsoid(system) if ellipsoid is None else ellipsoid).record
    model.metadata_["fit_from_store"] = summary
    return model, summary
