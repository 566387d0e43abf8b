"""`BasinSurrogate`: which attractor each state reaches, as a probability per attractor.

The stability surrogate (:mod:`surrogate.estimator`) learns one class against the other.  A system
of several attractors asks which of them a state reaches (:func:`solvers.attractor_labels`); this
estimator learns that answer: a deep ensemble of MLPs with one softmax output per class
(:class:`surrogate.ensemble.MLPEnsemble` with ``n_out = K``), trained with cross-entropy on labelled
points, gives each class's probability as the members' mean.

It has the scikit-learn shape (``fit`` returns ``self``, fitted attributes end in ``_``,
:attr:`classes_` orders the columns of :meth:`predict_proba`), reads points in the domain box's
coordinates like the stability surrogate (the box mapped to ``[-1, 1]``, periodic coordinates as
sine and cosine, optional Fourier features; :func:`surrogate.domain.network_inputs`), and answers
with the solver where it is unsure:

* a point is *unsure* where its top class probability falls below :attr:`verify_confidence_`;
* :meth:`calibrate_verification` sets that confidence on held-out labelled points, as the
  stability surrogate sets its margin (:func:`class_confidence`): the lowest that leaves at most
  ``max_error`` of them wrong among those the ensemble answers, widened by a slack in log-odds;
* :meth:`predict` / :meth:`answer` with ``verify=label_fn`` hand the unsure points to
  ``label_fn(z) -> class labels`` (a solver labelling: the surrogate imports no solver).

Saved models are one file of tensors and JSON (:mod:`surrogate.basin_file`); nothing is pickled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from .domain import BoxPoints, as_periodic, domain_of, n_network_inputs, network_inputs, periodic_phases
from .ensemble import DEFAULT_CHUNK, MLPEnsemble, entropy, mutual_information, train_ensemble
from .base import Estimator, NotFittedError
from .params import as_weights, check_params
from .verify import resolve_verifier

__all__ = ["BasinSurrogate", "BasinAnswers", "class_confidence", "UNCERTAINTY", "VERIFY_SLACK"]

#: The uncertainties :meth:`BasinSurrogate.uncertainty` reports.
UNCERTAINTY = ("mutual_information", "entropy", "margin")
#: Default widening [log-odds] of the calibrated confidence (the stability surrogate's slack).
VERIFY_SLACK = 3.0


@dataclass(frozen=True)
class BasinAnswers:
    """One query's answers, one entry per point (:meth:`BasinSurrogate.answer`).

    Attributes
    ----------
    proba : ndarray, shape (n, K), float64
        The ensemble's class probabilities, columns in the order of ``classes``.
    label : ndarray, shape (n,)
        The answer: the most probable class, the solver's where verified.
    uncertainty : ndarray, shape (n,), float64
        The members' uncertainty (the kind asked for).
    verified : ndarray of bool, shape (n,)
        The answers the solver gave.
    classes : tuple
        The classes, in the columns' order.
    """

    proba: np.ndarray
    label: np.ndarray
    uncertainty: np.ndarray
    verified: np.ndarray
    classes: tuple

    def shares(self) -> dict:
        """Each class's share of the points [-] (its basin stability, for points drawn from a box)."""
        n = max(len(self.label), 1)
        return {c: float(np.sum(self.label == c)) / n for c in self.classes}


def class_confidence(proba, y, max_error: float = 0.0005, slack: float = VERIFY_SLACK) -> float:
    """The lowest top-class probability that leaves at most ``max_error`` of held-out points wrong.

    Points whose top probability falls below the confidence are verified (so count as right); the
    others keep the ensemble's most probable class.  Of the ``n`` points, at most
    ``k = floor(max_error * n)`` may stay wrong: the confidence lies just above the top probability
    of the ``(k + 1)``-th surest error (``1 / K``, which verifies nothing, when there are at most ``k``
    errors), then moves ``slack`` further in log-odds, ``logit(c) -> logit(c) + slack``: a thousand
    held-out points do not show errors rarer than one in a thousand, and fresh points have such
    errors a little surer.  With two classes this is the stability surrogate's margin above and
    below 0.5 (:func:`surrogate.verify.verification_margin`), the same on both sides.

    Parameters
    ----------
    proba : array_like, shape (n, K)
        Class probabilities of held-out points [-].
    y : array_like of int, shape (n,)
        Their solver classes, as column indices.
    max_error : float
        Allowed share of wrong answers among all ``n`` points, in ``[0, 1)`` [-].
    slack : float
        Widening [log-odds], ``>= 0``.

    Returns
    -------
    float
        The confidence, in ``[1 / K, 1]``; 1 verifies every point short of certainty.
    """
    p = np.asarray(proba, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] == 0 or p.shape[1] < 2 or not np.all(np.isfinite(p)):
        raise ValueError("proba must be a non-empty (n, K >= 2) array of finite probabilities")
    y = np.asarray(y).reshape(-1)
    if y.shape != (p.shape[0],) or not np.issubdtype(y.dtype, np.integer) or y.min() < 0 or y.max() >= p.shape[1]:
        raise ValueError(f"y must hold {p.shape[0]} column indices in 0..{p.shape[1] - 1}")
    if not 0.0 <= float(max_error) < 1.0:
        raise ValueError(f"max_error must lie in [0, 1), got {max_error}")
    if not (0.0 <= float(slack) and math.isfinite(float(slack))):
        raise ValueError(f"slack must be a finite number >= 0 (log-odds), got {slack}")
    top = p.max(1)
    wrong = np.sort(top[p.argmax(1) != y])[::-1]  # the errors' top probabilities, surest first
    allowed = int(np.floor(float(max_error) * p.shape[0]))
    floor = 1.0 / p.shape[1]
    c = float(np.nextafter(wrong[allowed], np.inf)) if wrong.size > allowed else floor
    c = max(c, floor)
    if slack > 0 and c < 1.0:
        from scipy.special import expit, logit  # here: scipy's import stays off every command's start

        c = float(expit(logit(c) + float(slack)))
    return min(c, 1.0)


class BasinSurrogate(BoxPoints, Estimator):
    """Deep-ensemble classifier of the attractor each state reaches, over a domain box.

    Parameters
    ----------
    system : ODESystem-like, optional
        Supplies the domain box (``lower``, ``upper``), ``names``, ``units``, ``periodic`` and the
        ``fingerprint`` recorded with the model.  Optional when ``lower`` and ``upper`` are given.
    lower, upper : array_like, shape (dim,), optional
        Domain box [coordinate units]; default the system's.
    names, units : sequence of str, optional
        Coordinate names and units; default the system's, else ``x1..xn`` and ``"-"``.
    classes : sequence of str, optional
        The classes in the order of the columns (an attractor list's names); a label outside them
        is refused.  Default: the sorted distinct labels given to :meth:`fit`.
    n_members, hidden, activation, epochs, lr, weight_decay, batch_size, bootstrap, patience, seed :
        The ensemble and its training, as for :class:`surrogate.StabilitySurrogate`.
    periodic : dict of int to float, optional
        Coordinates the labels are periodic in, with their periods [coordinate units]; each reaches
        the networks as the sine and cosine of its phase.  Default: the system's ``periodic`` (the
        attractor labels wrap a periodic coordinate); ``{}`` for none.
    fourier : int
        Octaves of Fourier features of every input (default 0), for striped basins.
    out_of_domain : {"warn", "raise", "ignore"}
        What to do with points outside the domain box.
    chunk_size : int
        Points per chunk of the inference path.
    train_threads : int or None
        torch threads during :meth:`fit`.

    Attributes
    ----------
    classes_ : tuple of str
    members_ : MLPEnsemble
        ``n_out = len(classes_)``.
    lower_, upper_, names_, units_, periodic_, n_features_in_, fingerprint_ :
        The domain, as for the stability surrogate.
    verify_confidence_ : float or None
        The top-class probability below which verified queries ask the solver
        (:meth:`calibrate_verification`).
    label_fn_ : callable or None
        The labelling ``verify=True`` uses (given to :meth:`load`, or set by the caller).
    history_, metadata_ : dict
        The last fit's losses; the JSON-able record saved with the model.
    """

    def __init__(
        self,
        system=None,
        *,
        lower=None,
        upper=None,
        names: Sequence[str] | None = None,
        units: Sequence[str] | None = None,
        classes: Sequence[str] | None = None,
        n_members: int = 5,
        hidden: tuple[int, ...] = (32, 32, 32),
        activation: str = "silu",
        epochs: int = 100, lr: float = 1e-2, weight_decay: float = 0.0,
        batch_size: int = 128, bootstrap: bool = True, patience: int = 20,
        seed: int = 0,
        periodic: dict | None = None,
        fourier: int = 0,
        out_of_domain: str = "warn",
        chunk_size: int = DEFAULT_CHUNK,
        train_threads: int | None = 1,
    ) -> None:
        self.system, self.lower, self.upper, self.names, self.units = system, lower, upper, names, units
        self.classes = classes
        self.n_members, self.hidden, self.activation = n_members, hidden, activation
        self.epochs, self.lr, self.weight_decay = epochs, lr, weight_decay
        self.batch_size, self.bootstrap, self.patience, self.seed = batch_size, bootstrap, patience, seed
        self.periodic, self.fourier = periodic, fourier
        self.out_of_domain, self.chunk_size, self.train_threads = out_of_domain, chunk_size, train_threads

    # ------------------------------------------------------------------ set-up
    def _resolve_domain(self) -> None:
        lower, upper, names, units = domain_of(self.system, self.lower, self.upper, self.names, self.units)
        self.lower_, self.upper_, self.names_, self.units_ = lower, upper, names, units
        self.n_features_in_ = lower.size
        self.fingerprint_ = getattr(self.system, "fingerprint", None) if self.system is not None else None
        per = getattr(self.system, "periodic", None) if self.periodic is None else self.periodic
        self.periodic_ = as_periodic(per or None, lower.size)
        self.fourier_ = int(self.fourier)
        lo = torch.as_tensor(lower, dtype=torch.float64)
        hi = torch.as_tensor(upper, dtype=torch.float64)
        self._lo_t, self._hi_t = lo, hi
        self._center_t, self._inv_half_t = (hi + lo) / 2, 2.0 / (hi - lo)
        self._per_idx, self._per_freq = periodic_phases(self.periodic_)

    def _check_params(self) -> None:
        check_params(self)

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "members_")

    def _check_fitted(self) -> None:
        if not hasattr(self, "members_"):
            raise NotFittedError("This BasinSurrogate is not fitted yet: call fit(z, y) or BasinSurrogate.load(path)")

    def _scale(self, t: torch.Tensor) -> torch.Tensor:
        return network_inputs(t, self._center_t, self._inv_half_t, self._per_idx, self._per_freq, self.fourier_)

    def _indices(self, y, n: int, name: str) -> np.ndarray:
        """Labels ``y`` as column indices of :attr:`classes_`."""
        y = np.asarray(y).reshape(-1)
        if y.shape != (n,):
            raise ValueError(f"{name} must hold one label per point ({n}), got {y.size}")
        lookup = {c: i for i, c in enumerate(self.classes_)}
        idx = np.fromiter((lookup.get(str(v), -1) for v in y), dtype=np.int64, count=n)
        if (idx < 0).any():
            bad = sorted({str(v) for v in y[idx < 0]})
            raise ValueError(f"{name}: labels {bad[:5]} are not among the classes {list(self.classes_)}")
        return idx

    # ------------------------------------------------------------------ training
    def fit(self, z, y, *, warm_start: bool = False, sample_weight=None, z_val=None, y_val=None) -> "BasinSurrogate":
        """Train the ensemble on labelled points.

        Parameters
        ----------
        z : array_like, shape (n, dim)
            Training points [coordinate units].
        y : array_like, shape (n,)
            Their classes (attractor names; any labels, read as strings).  At least two classes must
            occur.  Undecided runs are no class: leave them out.
        warm_start : bool
            Continue from the current weights (same classes only).
        sample_weight : array_like, shape (n,), optional
            Non-negative weights of the training points.
        z_val, y_val : array_like, optional
            Validation data for early stopping (give both or neither).

        Returns
        -------
        BasinSurrogate
            ``self``; any earlier :attr:`verify_confidence_` is dropped (recalibrate).
        """
        check_params(self, fit=True)
        y_str = np.asarray([str(v) for v in np.asarray(y).reshape(-1)], dtype=object)
        classes = tuple(str(c) for c in self.classes) if self.classes is not None else tuple(sorted(set(y_str)))
        if len(set(classes)) != len(classes):
            raise ValueError(f"classes must differ from each other, got {list(classes)}")
        warm = bool(warm_start) and hasattr(self, "members_")
        if warm and classes != self.classes_:
            raise ValueError(f"warm_start needs the same classes: the model has {list(self.classes_)}, "
                             f"the labels give {list(classes)}")
        if not warm:
            for attr in ("members_", "classes_", "verify_confidence_", "history_", "metadata_"):
                self.__dict__.pop(attr, None)
            self._resolve_domain()
        zt = self._points(z, "z", None)
        n = zt.shape[0]
        self.classes_ = classes
        idx = self._indices(y_str, n, "y")
        if len(np.unique(idx)) < 2 or len(classes) < 2:
            raise ValueError(f"y holds one class only ({classes[int(idx[0])] if n else 'none'}): "
                             "a classifier needs two or more")
        w = as_weights(sample_weight, n)
        if (z_val is None) != (y_val is None):
            raise ValueError("give both z_val and y_val, or neither")
        x_val = yv = None
        if z_val is not None:
            zv = self._points(z_val, "z_val", None)
            yv = torch.from_numpy(self._indices(y_val, zv.shape[0], "y_val"))
            x_val = self._scale(zv)
        if not warm:
            self.members_ = MLPEnsemble(n_network_inputs(self.n_features_in_, len(self.periodic_), self.fourier_),
                                        tuple(self.hidden), int(self.n_members), self.activation,
                                        seed=int(self.seed), n_out=len(classes))
        n_fits = getattr(self, "n_fits_", 0) if warm else 0
        x = self._scale(zt)
        self.history_ = train_ensemble(
            self.members_, x, torch.from_numpy(idx), sample_weight=w, x_val=x_val, y_val=yv,
            epochs=int(self.epochs), lr=float(self.lr), weight_decay=float(self.weight_decay),
            batch_size=int(self.batch_size), bootstrap=bool(self.bootstrap), patience=int(self.patience),
            seed=int(self.seed) + 1_000_003 * n_fits, threads=self.train_threads)
        self.n_fits_ = n_fits + 1
        self.verify_confidence_ = None
        training = {"n_train": n, "counts": {c: int((idx == i).sum()) for i, c in enumerate(classes)},
                    "n_fits": self.n_fits_, "epochs_run": self.history_["epochs"],
                    "seconds": round(self.history_["seconds"], 4),
                    "train_accuracy": float(np.mean(self._argmax(x) == idx))}
        if x_val is not None:
            training["n_val"] = int(yv.numel())
            training["val_accuracy"] = float(np.mean(self._argmax(x_val) == yv.numpy()))
        self.metadata_ = {**(self.metadata_ if warm else {}), "training": training}
        return self

    def _argmax(self, x: torch.Tensor) -> np.ndarray:
        return self.members_.mean_proba(x, int(self.chunk_size)).argmax(1).numpy()

    # ------------------------------------------------------------------ queries
    def predict_proba(self, z, *, out_of_domain: str | None = None) -> np.ndarray:
        """Each class's probability, the members' mean, shape ``(batch, K)`` float64 (columns: :attr:`classes_`)."""
        self._check_fitted()
        t = self._points(z, "z", out_of_domain)
        return self.members_.mean_proba(self._scale(t), int(self.chunk_size)).numpy().astype(np.float64)

    def member_proba(self, z, *, out_of_domain: str | None = None) -> np.ndarray:
        """Each member's class probabilities, shape ``(n_members, batch, K)`` float64."""
        self._check_fitted()
        t = self._points(z, "z", out_of_domain)
        return self.members_.member_proba(self._scale(t), int(self.chunk_size)).numpy().astype(np.float64)

    def uncertainty(self, z, *, kind: str = "mutual_information", out_of_domain: str | None = None) -> np.ndarray:
        """The members' uncertainty at each point, ``(batch,)`` float64.

        ``"mutual_information"`` [nat]: the members' disagreement (BALD), where a label teaches most;
        ``"entropy"`` [nat] of the mean probabilities; ``"margin"`` [-]: one less the gap between the
        two most probable classes (1 where they tie).
        """
        if kind not in UNCERTAINTY:
            raise ValueError(f"kind must be one of {UNCERTAINTY}, got {kind!r}")
        self._check_fitted()
        t = self._points(z, "z", out_of_domain)
        return _uncertainty(self.members_.member_proba(self._scale(t), int(self.chunk_size)), kind)

    def predict(self, z, *, verify=None, confidence: float | None = None,
                out_of_domain: str | None = None) -> np.ndarray:
        """The class of each point: the most probable, the solver's where the ensemble is unsure.

        Parameters
        ----------
        z : array_like, shape (dim,) or (batch, dim)
            Query points [coordinate units].
        verify : callable or bool, optional
            ``label_fn(z) -> labels (k,)``, called once on the points whose top probability is below
            ``confidence``; ``True``: the ``label_fn_`` given to :meth:`load`.
        confidence : float, optional
            The top probability below which ``verify`` answers (default :attr:`verify_confidence_`).

        Returns
        -------
        ndarray of str, shape (batch,)
        """
        return self.answer(z, verify=verify, confidence=confidence, out_of_domain=out_of_domain).label

    def answer(self, z, *, verify=None, confidence: float | None = None, out_of_domain: str | None = None,
               kind: str = "mutual_information") -> BasinAnswers:
        """Probabilities, answer, uncertainty and who answered, in one pass (:class:`BasinAnswers`)."""
        if kind not in UNCERTAINTY:
            raise ValueError(f"kind must be one of {UNCERTAINTY}, got {kind!r}")
        self._check_fitted()
        label_fn = resolve_verifier(verify, getattr(self, "label_fn_", None))
        t = self._points(z, "z", out_of_domain)
        mp = self.members_.member_proba(self._scale(t), int(self.chunk_size))
        p = mp.mean(0).numpy().astype(np.float64)
        classes = np.asarray(self.classes_, dtype=object)
        label = classes[p.argmax(1)]
        verified = np.zeros(len(p), dtype=bool)
        if label_fn is not None:
            c = self._confidence(confidence)
            verified = p.max(1) < c
            if verified.any():
                got = np.asarray(label_fn(t.numpy()[verified]), dtype=object).reshape(-1)
                if got.shape != (int(verified.sum()),):
                    raise ValueError(f"label_fn returned {got.size} labels for {int(verified.sum())} points")
                label[verified] = [str(v) for v in got]
        return BasinAnswers(p, label, _uncertainty(mp, kind), verified, self.classes_)

    def _confidence(self, confidence) -> float:
        c = getattr(self, "verify_confidence_", None) if confidence is None else confidence
        if c is None:
            raise ValueError("verify needs a confidence: pass confidence=... or call calibrate_verification")
        if isinstance(c, bool) or not isinstance(c, (int, float, np.floating)) or not 0.0 <= float(c) <= 1.0:
            raise ValueError(f"confidence must be a probability in [0, 1], got {c!r}")
        return float(c)

    def score(self, z, y) -> float:
        """Accuracy of :meth:`predict` (no verification) on labelled points [-]."""
        self._check_fitted()
        idx = self._indices(y, self._points(z, "z", "ignore").shape[0], "y")
        return float(np.mean(self.predict_proba(z, out_of_domain="ignore").argmax(1) == idx))

    def calibrate_verification(self, z, y, *, max_error: float = 0.0005, slack: float = VERIFY_SLACK) -> float:
        """Set :attr:`verify_confidence_` on held-out labelled points (:func:`class_confidence`); return it."""
        self._check_fitted()
        p = self.predict_proba(z, out_of_domain="ignore")
        self.verify_confidence_ = class_confidence(p, self._indices(y, len(p), "y"), max_error, slack)
        self.metadata_["verification"] = {"confidence": self.verify_confidence_, "max_error": float(max_error),
                                          "slack": float(slack), "n_points": int(len(p))}
        return self.verify_confidence_

    # ------------------------------------------------------------------ files
    def save(self, path):
        """Write the fitted model to ``path`` (one file; :mod:`surrogate.basin_file`); returns the path."""
        from .basin_file import save_basin_model

        return save_basin_model(self, path)

    @classmethod
    def load(cls, path, system=None, *, label_fn=None, out_of_domain: str = "warn") -> "BasinSurrogate":
        """A model saved by :meth:`save`; ``system`` is checked against the recorded fingerprint, and
        ``label_fn`` is what ``verify=True`` calls."""
        from .basin_file import load_basin_model

        est = load_basin_model(cls, path, system, out_of_domain)
        est.label_fn_ = label_fn
        return est


def _uncertainty(mp: torch.Tensor, kind: str) -> np.ndarray:
    """``kind`` of members' class probabilities ``mp (members, batch, K)``, float64 ``(batch,)``."""
    if kind == "entropy":
        return entropy(mp).numpy()
    if kind == "mutual_information":
        return mutual_information(mp).numpy()
    top2 = mp.double().mean(0).topk(2, dim=1).values
    return (1.0 - (top2[:, 0] - top2[:, 1])).numpy()
