"""`StabilitySurrogate`: P(stable) over a system's domain box from a deep ensemble of MLPs.

The estimator follows scikit-learn's shape: ``__init__`` only stores parameters, :meth:`fit`
validates, sets the fitted attributes (trailing underscore) and returns ``self``, and every query
checks that the model is fitted.  Inputs are analysis coordinates ``z`` [system units], scaled
affinely from the domain box ``[lower, upper]`` to ``[-1, 1]`` before they reach the networks
(:mod:`surrogate.ensemble`).  Queries accept numpy arrays and torch tensors, one point ``(dim,)``
or a batch ``(batch, dim)``, and return numpy arrays ``(batch,)`` (``(batch, 2)`` from :meth:`predict_proba`).

:meth:`StabilitySurrogate.predict_proba` is shaped as scikit-learn shapes it: ``(batch, 2)``, a
column per class of :attr:`~StabilitySurrogate.classes_` (``[False, True]``: unstable, stable).
:meth:`StabilitySurrogate.stable_proba` is its second column alone, P(stable) as a ``(batch,)``
vector: what thresholds, slices, clearing times and acquisition functions read.

Saved models (:meth:`StabilitySurrogate.save`) are one file: a dict of tensors and JSON strings
written with ``torch.save`` and read with ``torch.load(..., weights_only=True)``; nothing is
pickled.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from .base import Estimator, NotFittedError
from .domain import BoxPoints, Inputs, OutOfDomainWarning, as_periodic, domain_of, n_network_inputs, periodic_phases
from .ensemble import DEFAULT_CHUNK, MLPEnsemble, train_ensemble
from .model_file import FILE_FORMAT, ModelFile, describe_model, load_model, save_model
from .params import as_weights, check_params, check_warm_compatible, lookahead_of
from .answers import UNCERTAINTY_KINDS, Answers, uncertainty_of
from .calibration import Calibration
from .cascade import Passage, through
from .threshold import as_labels, check_threshold
from .verify import as_margin, resolve_verifier, verified_labels

__all__ = ["StabilitySurrogate", "NotFittedError", "OutOfDomainWarning", "FILE_FORMAT"]

_FITTED = ("members_", "history_", "metadata_", "threshold_", "calibration_", "verify_margin_", "n_fits_", "screen_")


class StabilitySurrogate(BoxPoints, Answers, Calibration, Estimator):
    """Deep-ensemble classifier of stability over a domain box, with a conservative threshold.

    Parameters
    ----------
    system : ODESystem-like, optional
        Supplies the domain box (``lower``, ``upper``), ``names``, ``units`` and the
        ``fingerprint`` / ``describe()`` recorded with the model.  Optional when ``lower`` and
        ``upper`` are given.
    lower, upper : array_like, shape (dim,), optional
        Domain box [coordinate units]; default ``system.lower`` / ``system.upper``.  Inputs are
        scaled from this box to ``[-1, 1]``.
    names, units : sequence of str, optional
        Coordinate names and units; default from ``system``, else ``x1..xn`` and ``"-"``.
    horizon : float, optional
        Simulation horizon of the labels [s]; recorded only.
    kind : str, optional
        How the labels were made (e.g. ``"forward"``, ``"tlroa"``); recorded only.
    n_members : int
        Number of ensemble members.
    hidden : tuple of int
        Hidden-layer widths of each member.
    activation : {"relu", "tanh", "silu"}
        Hidden-layer activation.
    epochs : int
        Maximum training epochs per :meth:`fit` (warm starts included).
    lr : float
        Initial Adam step size (cosine decay to ``lr / 50``).
    weight_decay : float
        Adam L2 penalty.
    batch_size : int
        Points per member per optimisation step.
    bootstrap : bool
        Train each member on its own bootstrap resample of the training points.
    patience : int
        Early-stopping patience [epochs], used when validation data are given to :meth:`fit`.
    seed : int
        The only source of randomness: initial weights, bootstrap draws and batch order.
    periodic : dict of int to float, optional
        Coordinates the *label* is periodic in, with their periods [coordinate units] (``system.periodic``
        for labels modulo the period).  Each reaches the networks as the sine and cosine of its phase,
        so the learned set is periodic in it.  Default none: the plant's strict labels tell theta0
        from theta0 + 2 pi, so its angles stay linear.
    fourier : int
        Octaves of Fourier features (default 0: none): each network input ``x`` (the box mapped to
        ``[-1, 1]``, a periodic coordinate's sine and cosine) is also read as ``sin(2^k pi x)`` and
        ``cos(2^k pi x)``, ``k < fourier``, so that the networks resolve thin or striped sets they
        would smooth over (Tancik et al., 2020); 5 for the driven pendulum's striped basin.
    lookahead, lookahead_steps : float, int
        Read each point as the system's integration state a flow of ``lookahead`` [s] after it
        (``system.lookahead_state``: ``lookahead_steps`` fixed RK4 steps, no events).  The region's
        boundary is invariant under the flow and states on its two sides draw apart, so a short look
        ahead widens a thin, curved boundary (d = 8: benchmarks/README.md).  Needs the system (also to
        load the model: ``load(path, system=...)``), no ``periodic``; a staged system's look ahead
        crosses its switches.  None: the point.
    out_of_domain : {"warn", "raise", "ignore"}
        What to do with points outside the domain box, in :meth:`fit` and in queries (overridable
        per call): warn with the count (:class:`OutOfDomainWarning`), raise ``ValueError``, or
        nothing.
    chunk_size : int
        Points per chunk of the inference path (bounds memory to about
        ``n_members * chunk_size * max(hidden) * 4`` bytes).
    train_threads : int or None
        torch threads during :meth:`fit`, restored afterwards (``None``: torch's setting).  One
        is fastest for these small mini-batches, and robust when other processes share the
        cores.  Queries use torch's setting.

    Attributes
    ----------
    members_ : MLPEnsemble
        The trained members (``len(members_) == n_members``; ``members_.member(i)`` is member
        ``i`` as a plain ``torch.nn.Sequential`` on scaled inputs).
    lower_, upper_ : numpy.ndarray, shape (dim,)
        The domain box used [coordinate units].
    names_, units_ : tuple of str
    n_features_in_ : int
        The dimension ``dim``.
    periodic_ : dict of int to float
        The checked ``periodic`` (empty: none).
    fingerprint_ : str or None
        Fingerprint of the system the model was trained for.
    threshold_ : float or None
        Decision threshold set by :meth:`calibrate` (``None``: :meth:`predict` uses 0.5).
    calibration_ : ThresholdResult or None
        The result of the last :meth:`calibrate`.
    verify_margin_ : (float, float) or None
        Unsure interval ``(below, above)`` the threshold of verified queries [-], set by
        :meth:`calibrate_verification` (:mod:`surrogate.verify`).
    screen_ : Cascade or None
        The first stages of the answers, set by :meth:`fit_screen` (:mod:`surrogate.cascade`): small
        networks on the plain point and part way along the look ahead that answer for the model
        wherever held-out points show them sure, so that a query pays for the whole look ahead only
        nearest the boundary.
    label_fn_ : callable or None
        The labelling ``verify=True`` uses, as given to :meth:`load` (or set by the caller).
    history_ : dict
        Per-epoch losses of the last :meth:`fit` (see :func:`surrogate.ensemble.train_ensemble`).
    metadata_ : dict
        JSON-able record saved with the model: system, domain, horizon, label kind,
        hyperparameters, training metrics, calibration, package version.  Callers may add keys.
    n_fits_ : int
        Number of :meth:`fit` calls that trained this ensemble (warm starts counted).
    """

    def __init__(
        self,
        system=None,
        *,
        lower=None,
        upper=None,
        names: Sequence[str] | None = None,
        units: Sequence[str] | None = None,
        horizon: float | None = None,
        kind: str | None = None,
        n_members: int = 5,
        hidden: tuple[int, ...] = (32, 32, 32),
        activation: str = "silu",
        # the training schedule, as in surrogate.ensemble.train_ensemble
        epochs: int = 60, lr: float = 1e-2, weight_decay: float = 0.0,
        batch_size: int = 128, bootstrap: bool = True, patience: int = 20,
        seed: int = 0,
        periodic: dict | None = None,
        fourier: int = 0,
        lookahead: float | None = None,
        lookahead_steps: int = 20,
        out_of_domain: str = "warn",
        chunk_size: int = DEFAULT_CHUNK,
        train_threads: int | None = 1,
    ) -> None:
        # every parameter kept as given (scikit-learn's get_params / set_params read them back)
        self.system, self.lower, self.upper, self.names, self.units = system, lower, upper, names, units
        self.horizon, self.kind = horizon, kind
        self.n_members, self.hidden, self.activation = n_members, hidden, activation
        self.epochs, self.lr, self.weight_decay = epochs, lr, weight_decay
        self.batch_size, self.bootstrap, self.patience, self.seed = batch_size, bootstrap, patience, seed
        self.periodic, self.fourier = periodic, fourier
        self.lookahead, self.lookahead_steps = lookahead, lookahead_steps
        self.out_of_domain, self.chunk_size, self.train_threads = out_of_domain, chunk_size, train_threads

    # ------------------------------------------------------------------ set-up
    def _resolve_domain(self) -> None:
        lower, upper, names, units = domain_of(self.system, self.lower, self.upper, self.names, self.units)
        dim = lower.size
        sys_ = self.system
        self.lower_, self.upper_ = lower, upper
        self.names_, self.units_ = names, units
        self.n_features_in_ = dim
        self.fingerprint_ = getattr(sys_, "fingerprint", None) if sys_ is not None else None
        self.periodic_ = as_periodic(self.periodic, dim)
        self.fourier_ = int(self.fourier)  # the octaves the networks are built for, fixed with them
        self.lookahead_ = lookahead_of(self)
        if self.lookahead_ is not None and self.periodic_:
            raise ValueError("lookahead reads the integration state, whose coordinates are not the points' own: "
                             "it does not take periodic coordinates")
        self.n_inputs_ = dim if self.lookahead_ is None or sys_ is None else int(getattr(sys_, "state_dim", dim))
        self._set_scaling()

    def _set_scaling(self) -> None:
        self._lo_t = torch.as_tensor(self.lower_, dtype=torch.float64)
        self._hi_t = torch.as_tensor(self.upper_, dtype=torch.float64)
        lo, hi = self._lo_t, self._hi_t
        self._point_center_t, self._point_inv_half_t = (hi + lo) / 2, 2.0 / (hi - lo)  # the screen's scaling
        if self.lookahead_ is not None and self.system is not None:  # the box as integration states
            zero, st = torch.zeros(2, dtype=torch.float64), torch.zeros(2, dtype=torch.long)
            corners = self.system.to_state(torch.stack([lo, hi]), zero, st).to(torch.float64)
            lo, hi = corners.min(0).values, corners.max(0).values
        self._center_t = (hi + lo) / 2
        self._inv_half_t = 2.0 / (hi - lo)
        self._per_idx, self._per_freq = periodic_phases(self.periodic_)

    def _check_params(self) -> None:
        check_params(self)

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "members_")

    def _check_fitted(self) -> None:
        if not hasattr(self, "members_"):
            raise NotFittedError(
                "This StabilitySurrogate is not fitted yet: call fit(z, y) or StabilitySurrogate.load(path)"
            )

    # ------------------------------------------------------------------ points
    def _inputs(self) -> Inputs:
        """What the networks read of validated points: plain, along and after the look ahead."""
        return Inputs(self.system, self.lookahead_, int(self.chunk_size), (self._point_center_t, self._point_inv_half_t),
                      (self._center_t, self._inv_half_t), (self._per_idx, self._per_freq), self.fourier_)

    def _scale(self, t: torch.Tensor) -> torch.Tensor:
        """The networks' float32 inputs (:func:`surrogate.domain.network_inputs`), of the state after the
        look ahead where the model has one."""
        return self._inputs().model(t)

    def _model_proba(self, t: torch.Tensor) -> np.ndarray:
        """The model's own P(stable), float64, of validated points ``t`` (no screen)."""
        return self.members_.mean_proba(self._scale(t), int(self.chunk_size)).numpy().astype(np.float64)

    def _passage(self, t: torch.Tensor, view, uncertainty=None, model: bool = True) -> Passage:
        """Where the points ``t`` leave the cascade ``view = (cascade, intervals)`` (None: no screen answers);
        ``model=False``: without the model's inputs of the rest."""
        cascade, intervals = view or (None, None)
        return through(cascade, intervals, t, self._inputs(), int(self.chunk_size), uncertainty, model)

    def _proba(self, t: torch.Tensor, view) -> tuple[np.ndarray, np.ndarray | None]:
        """P(stable) of validated points ``t``: a screen's where one of the cascade ``view = (cascade,
        intervals)`` is sure, the model's elsewhere; and the mask of the screens' answers (None without a view)."""
        if view is None:
            return self._model_proba(t), None
        out = self._passage(t, view)
        p, rest = out.p, out.rest
        if rest.any():
            p[rest] = self.members_.mean_proba(out.inputs, int(self.chunk_size)).numpy().astype(np.float64)
        return p, ~rest

    @property
    def decision_threshold(self) -> float:
        """The P(stable) at or above which an answer that names no threshold is stable [-]:
        ``threshold_`` (set by :meth:`calibrate`), else 0.5."""
        thr = getattr(self, "threshold_", None)
        return 0.5 if thr is None else float(thr)

    def _verify_margin(self, margin) -> tuple[float, float]:
        """The unsure interval of verified answers: ``margin``, else ``verify_margin_``, checked."""
        margin = getattr(self, "verify_margin_", None) if margin is None else margin
        if margin is None:
            raise ValueError("verify needs a margin: pass margin=... or call calibrate_verification")
        return as_margin(margin)

    def _screen_for(self, threshold: float | None = None, margin=(0.0, 0.0)):
        """``(cascade, intervals)`` where the screens' answers are the model's at ``threshold`` (default the
        model's) with the verification ``margin``; None where they have no intervals for them."""
        scr = getattr(self, "screen_", None)
        if scr is None:
            return None
        ivs = scr.intervals(self.decision_threshold if threshold is None else float(threshold), as_margin(margin))
        return None if ivs is None else (scr, ivs)

    # ------------------------------------------------------------------ training
    def fit(
        self,
        z,
        y,
        *,
        warm_start: bool = False,
        sample_weight=None,
        z_val=None,
        y_val=None,
    ) -> "StabilitySurrogate":
        """Train the ensemble on labelled points.

        Parameters
        ----------
        z : array_like or torch.Tensor, shape (n, dim)
            Training points [coordinate units].
        y : array_like, shape (n,)
            Labels: True / 1 = stable, False / 0 = unstable.  Both classes must occur.
        warm_start : bool
            Continue from the current weights (a new Adam state and schedule, up to ``epochs``
            epochs, a fresh bootstrap draw) instead of re-initialising; used by an active-learning
            loop that retrains each round.  Ignored on a model that is not fitted yet.
        sample_weight : array_like, shape (n,), optional
            Non-negative weights of the training points.
        z_val, y_val : array_like, optional
            Validation data for early stopping: each member keeps its weights of lowest
            validation loss.  Give both or neither.

        Returns
        -------
        StabilitySurrogate
            ``self``.  Any earlier calibration is dropped (``threshold_ = None``): the model
            changed, so recalibrate.
        """
        check_params(self, fit=True)
        warm = bool(warm_start) and hasattr(self, "members_")
        if warm:
            check_warm_compatible(self)
        else:  # a cold fit that fails leaves the estimator unfitted, never half-updated
            for attr in _FITTED:
                self.__dict__.pop(attr, None)
            self._resolve_domain()
        zt = self._points(z, "z", None)
        n = zt.shape[0]
        stable = as_labels(y, n, "y")
        n_stable = int(stable.sum())
        if n_stable in (0, n):
            which = "stable" if n_stable == n else "unstable"
            raise ValueError(f"y holds only {which} points: a stability classifier needs both classes")
        w = as_weights(sample_weight, n)
        if (z_val is None) != (y_val is None):
            raise ValueError("give both z_val and y_val, or neither")
        x_val = yv = None
        if z_val is not None:
            zv = self._points(z_val, "z_val", None)
            yv_np = as_labels(y_val, zv.shape[0], "y_val")
            x_val, yv = self._scale(zv), torch.from_numpy(yv_np.astype(np.float32))

        n_fits = getattr(self, "n_fits_", 0) if warm else 0
        if not warm:
            self.members_ = MLPEnsemble(n_network_inputs(self.n_inputs_, len(self.periodic_), self.fourier_),
                                        tuple(self.hidden), int(self.n_members), self.activation, seed=int(self.seed))
        x = self._scale(zt)  # the networks' inputs, once (a look ahead is a flow of every point)
        history = train_ensemble(
            self.members_,
            x,
            torch.from_numpy(stable.astype(np.float32)),
            sample_weight=w,
            x_val=x_val,
            y_val=yv,
            epochs=int(self.epochs),
            lr=float(self.lr),
            weight_decay=float(self.weight_decay),
            batch_size=int(self.batch_size),
            bootstrap=bool(self.bootstrap),
            patience=int(self.patience),
            seed=int(self.seed) + 1_000_003 * n_fits,
            threads=self.train_threads,
        )
        self.n_fits_ = n_fits + 1
        self.history_ = history
        self.threshold_ = None
        self.calibration_ = None
        self.verify_margin_ = None
        self.screen_ = None

        training = {
            "n_train": n,
            "n_stable": n_stable,
            "warm_start": warm,
            "n_fits": self.n_fits_,
            "epochs_run": history["epochs"],
            "seconds": round(history["seconds"], 4),
            "final_train_loss": history["train_loss"][-1],
            "train_accuracy": self._accuracy(x, stable),
        }
        if x_val is not None:
            training["n_val"] = int(yv.numel())
            training["best_val_loss"] = history["best_val_loss"]
            training["best_epoch"] = history["best_epoch"]
            training["val_accuracy"] = self._accuracy(x_val, yv_np)
        meta = dict(getattr(self, "metadata_", {})) if warm else {}
        meta.update(self._describe())
        meta["training"] = training
        meta["threshold"] = None
        meta["calibration"] = None
        meta["verify_margin"] = None
        meta["screen"] = None
        self.metadata_ = meta
        return self

    def _accuracy(self, x: torch.Tensor, y: np.ndarray) -> float:
        """:meth:`score` at 0.5 on the networks' inputs ``x`` (what :meth:`fit` already made of its points)."""
        return float(np.mean((self.members_.mean_proba(x, int(self.chunk_size)).numpy() >= 0.5) == y))

    def _describe(self) -> dict:
        """The metadata entries that describe the model (everything but training results)."""
        return describe_model(self)

    # ------------------------------------------------------------------ queries
    @property
    def classes_(self) -> np.ndarray:
        """:meth:`predict_proba`'s columns: ``[False, True]`` (unstable, stable), as :meth:`predict` answers."""
        self._check_fitted()
        return np.array([False, True])

    def predict_proba(self, z, *, out_of_domain: str | None = None, screen: bool = True) -> np.ndarray:
        """Both classes' probabilities, as scikit-learn's classifiers give them: ``(batch, 2)`` float64,
        the columns in the order of :attr:`classes_`, P(unstable) then P(stable) (:meth:`stable_proba`).

        The parameters are :meth:`stable_proba`'s.  :meth:`predict` cuts P(stable) at the model's
        calibrated threshold (``threshold_``), not at the larger column.
        """
        p = self.stable_proba(z, out_of_domain=out_of_domain, screen=screen)
        return np.stack([1.0 - p, p], axis=1)

    def stable_proba(self, z, *, out_of_domain: str | None = None, screen: bool = True) -> np.ndarray:
        """P(stable), the ensemble mean of the members' probabilities; the screen's where it answers.

        Parameters
        ----------
        z : array_like or torch.Tensor, shape (dim,) or (batch, dim)
            Query points [coordinate units].
        out_of_domain : {"warn", "raise", "ignore"}, optional
            Overrides the constructor's policy for this call.
        screen : bool
            Let the screen (``screen_``, :meth:`fit_screen`) answer where it is sure: there its P lies on
            the same side of the model's threshold as the model's (:mod:`surrogate.screen`), not at the
            same value, so cut it at ``threshold_`` only (:meth:`predict` with another threshold asks
            the model itself).  False: the model's P everywhere.

        Returns
        -------
        numpy.ndarray, shape (batch,), float64
            P(stable) in ``[0, 1]`` (shape ``(1,)`` for one point): :meth:`predict_proba`'s second column.
        """
        self._check_fitted()
        t = self._points(z, "z", out_of_domain)
        return self._proba(t, self._screen_for() if screen else None)[0]

    def network_inputs(self, z, *, out_of_domain: str | None = None) -> np.ndarray:
        """The inputs the ensemble's networks read for points ``z``: the model's two steps before them.

        First the look ahead, where the model has one (``lookahead_``: the integration state after
        that much of the system's flow, :meth:`solvers.ODESystem.lookahead_state`; a flow that
        overflowed reads as far away); then the box mapped to ``[-1, 1]``, periodic coordinates as
        sine and cosine, with the Fourier features (:func:`surrogate.domain.network_inputs`).

        Returns
        -------
        numpy.ndarray, shape (batch, n_inputs), float32
        """
        self._check_fitted()
        return self._scale(self._points(z, "z", out_of_domain)).numpy()

    def screened(self, z, *, out_of_domain: str | None = None) -> np.ndarray:
        """Bool ``(batch,)``: True where a screen of the cascade answers :meth:`stable_proba` (all False
        without one)."""
        return ~np.isnan(self.screen_proba(z, out_of_domain=out_of_domain))

    def screen_proba(self, z, *, out_of_domain: str | None = None) -> np.ndarray:
        """The P(stable) :meth:`stable_proba` gives where a screen of the cascade answers, NaN where none
        does (the model's to answer), float64 ``(batch,)``; no call of the model."""
        self._check_fitted()
        t = self._points(z, "z", out_of_domain)
        return self._passage(t, self._screen_for(), model=False).p

    def member_proba(self, z, *, out_of_domain: str | None = None) -> np.ndarray:
        """Each member's P(stable), shape ``(n_members, batch)`` float64."""
        self._check_fitted()
        t = self._points(z, "z", out_of_domain)
        return self.members_.member_proba(self._scale(t), int(self.chunk_size)).numpy().astype(np.float64)

    def predict(self, z, threshold: float | None = None, *, out_of_domain: str | None = None,
                verify=None, margin: float | None = None, return_verified: bool = False):
        """Stable (True) where ``stable_proba(z) >= threshold``; optionally verified where unsure.

        Parameters
        ----------
        z : array_like or torch.Tensor, shape (dim,) or (batch, dim)
            Query points [coordinate units].
        threshold : float, optional
            Probability cut (above 1: nothing is called stable); default ``threshold_`` if :meth:`calibrate` set one,
            else 0.5.
        out_of_domain : {"warn", "raise", "ignore"}, optional
            Overrides the constructor's policy for this call.
        verify : callable or bool, optional
            Label the unsure points (``threshold - below < p < threshold + above``) with
            ``verify(z) -> bool array`` instead of answering from the ensemble; ``True`` uses
            ``label_fn_`` (given to :meth:`load`).  See :mod:`surrogate.verify`.
        margin : float or (float, float), optional
            Unsure interval ``(below, above)`` [-] for ``verify`` (a number: both); default
            ``verify_margin_``.
        return_verified : bool
            Also return which answers came from the labelling.

        Returns
        -------
        numpy.ndarray, shape (batch,), bool
            Or ``(labels, verified)``, two such arrays, with ``return_verified=True``.
        """
        threshold = self.decision_threshold if threshold is None else check_threshold(threshold)
        label_fn = resolve_verifier(verify, getattr(self, "label_fn_", None))
        self._check_fitted()
        if label_fn is None:
            t = self._points(z, "z", out_of_domain)
            labels = self._proba(t, self._screen_for(threshold))[0] >= float(threshold)
            return (labels, np.zeros(labels.shape, bool)) if return_verified else labels
        margin = self._verify_margin(margin)
        t = self._points(z, "z", out_of_domain)
        p = self._proba(t, self._screen_for(threshold, margin))[0]
        labels, verified = verified_labels(p, t.numpy(), float(threshold), margin, label_fn)
        return (labels, verified) if return_verified else labels

    def uncertainty(self, z, kind: str = "mutual_information", *, out_of_domain: str | None = None) -> np.ndarray:
        """Disagreement or uncertainty of the ensemble at ``z``.

        Parameters
        ----------
        z : array_like or torch.Tensor, shape (dim,) or (batch, dim)
            Query points [coordinate units].
        kind : {"mutual_information", "std", "entropy"}
            ``"mutual_information"``: ``H(mean p) - mean H(p_m)`` [nat], the members'
            disagreement (epistemic; BALD).  ``"std"``: standard deviation of the members'
            probabilities (population, ``ddof=0``).  ``"entropy"``: predictive entropy
            ``H(mean p)`` [nat] (total uncertainty, largest at p = 0.5).
        out_of_domain : {"warn", "raise", "ignore"}, optional
            Overrides the constructor's policy for this call.

        Returns
        -------
        numpy.ndarray, shape (batch,), float64
        """
        if kind not in UNCERTAINTY_KINDS:
            raise ValueError(f"kind must be one of {UNCERTAINTY_KINDS}, got {kind!r}")
        self._check_fitted()
        t = self._points(z, "z", out_of_domain)
        return uncertainty_of(self.members_.member_proba(self._scale(t), int(self.chunk_size)), kind)

    def score(self, z, y, *, out_of_domain: str | None = None) -> float:
        """Accuracy of :meth:`predict` against labels ``y`` (1 / True = stable)."""
        stable = as_labels(y, None, "y")
        pred = self.predict(z, out_of_domain=out_of_domain)
        if pred.shape[0] != stable.shape[0]:
            raise ValueError(f"y has {stable.shape[0]} entries but there are {pred.shape[0]} points")
        return float(np.mean(pred == stable))

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike) -> Path:
        """Write the model to one file, atomically (:func:`surrogate.model_file.save_model`).

        Parameters
        ----------
        path : str or path-like
            Destination; its directory must exist.

        Returns
        -------
        pathlib.Path
            ``path``.
        """
        self._check_fitted()
        return save_model(self, path)

    @classmethod
    def load(cls, path: "str | os.PathLike | ModelFile", system=None, label_fn=None, *,
             out_of_domain: str = "warn") -> "StabilitySurrogate":
        """Read a model written by :meth:`save` (:func:`surrogate.model_file.load_model`).

        Parameters
        ----------
        path : str, path-like or ModelFile
            The file, or the file already read (:func:`surrogate.model_file.read_model_file`: its
            metadata tell which system to give, without reading the file twice).
        system : ODESystem-like, optional
            The system the model will be used with; its ``fingerprint`` must equal the saved one.
        label_fn : callable, optional
            ``z -> bool labels`` of that system, kept as ``label_fn_`` for ``predict(z, verify=True)``
            (``sampling.systems.load_with_labeller`` finds a saved model's system and labeller).
        out_of_domain : {"warn", "raise", "ignore"}
            Handling of points outside the domain box by the loaded model (the class default;
            the setting the model was saved with is not restored).

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist.
        ValueError
            If the file is truncated, corrupt or not a surrogate file, or if ``system``'s
            fingerprint differs from the one the model was trained for.
        """
        if label_fn is not None and not callable(label_fn):
            raise ValueError(f"label_fn must be callable, got {type(label_fn).__name__}")
        est = load_model(cls, path, system, out_of_domain)
        est.label_fn_ = label_fn
        return est


