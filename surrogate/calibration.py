"""`StabilitySurrogate`'s calibration: its threshold, its verification margin and its screen.

Each is chosen on held-out points after a fit and saved with the model; a new fit drops all
three, a new threshold the margin and the screen, a new margin the screen (each was chosen for
what came before it).  A mixin of :class:`surrogate.StabilitySurrogate`, apart only to keep one
module one sitting's read.
"""

from __future__ import annotations

import numpy as np
import torch

from .screen import SCREEN_EPOCHS, SCREEN_HIDDEN, SCREEN_MEMBERS, SCREEN_SLACK, Screen, train_screen
from .threshold import ThresholdResult, conservative_threshold
from .verify import verification_margin

__all__ = ["Calibration"]


class Calibration:
    """:meth:`calibrate`, :meth:`calibrate_verification` and :meth:`fit_screen` of a fitted estimator."""

    def calibrate(self, z_val, y_val, max_false_stable: float = 0.01, groups=None,
                  confidence: float | None = None) -> ThresholdResult:
        """Set ``threshold_`` to the conservative threshold on held-out labelled points.

        Parameters
        ----------
        z_val : array_like or torch.Tensor, shape (n, dim)
            Validation points [coordinate units], not used in training.
        y_val : array_like, shape (n,)
            Their labels, 1 / True = stable.
        max_false_stable : float
            Target rate of unstable points called stable (see
            :func:`surrogate.threshold.conservative_threshold`).
        groups : array_like, shape (n,), optional
            A group name per point: the target then holds within each group.
        confidence : float, optional
            The target then holds on fresh points with this probability (in ``(0, 1)``).

        Returns
        -------
        ThresholdResult
            Also stored as ``calibration_`` and in ``metadata_["calibration"]``.
        """
        p = self.predict_proba(z_val, screen=False)
        result = conservative_threshold(p, y_val, max_false_stable, groups=groups, confidence=confidence)
        self.threshold_ = result.threshold
        self.calibration_ = result
        self.metadata_["threshold"] = result.threshold
        self.metadata_["calibration"] = result.to_dict()
        self.verify_margin_ = None  # chosen for the old threshold, as the screen
        self.metadata_["verify_margin"] = None
        self._drop_screen()
        return result

    def _drop_screen(self) -> None:
        self.screen_ = None
        self.metadata_["screen"] = None

    def calibrate_verification(self, z_val, y_val, max_error: float = 0.0005,
                               slack: float = 3.0) -> tuple[float, float]:
        """Set ``verify_margin_`` from held-out labelled points (:func:`surrogate.verify.verification_margin`).

        Parameters
        ----------
        z_val : array_like, shape (n, dim)
            Held-out points [coordinate units] (e.g. boundary-band validation points).
        y_val : array_like, shape (n,)
            Their solver labels (True / 1 = stable).
        max_error : float
            Allowed share of wrong verified answers on these points [-].
        slack : float
            Widening of both edges of the narrowest such margin, in log-odds [-] (3: a factor of 20 in
            the odds), chosen with ``benchmarks/bench_verify.py --slack-sweep`` (its figures:
            benchmarks/README.md).

        Returns
        -------
        (float, float)
            The margin ``(below, above)`` [-], also in ``metadata_["verify_margin"]`` (saved with
            the model).
        """
        p = self.predict_proba(z_val, screen=False)
        self.verify_margin_ = verification_margin(p, y_val, self.decision_threshold, max_error, slack)
        self.metadata_["verify_margin"] = list(self.verify_margin_)
        self._drop_screen()  # chosen for the old margin
        return self.verify_margin_

    def fit_screen(self, z_fit, z_cal, *, groups: dict | None = None, hidden: tuple[int, ...] = SCREEN_HIDDEN,
                   n_members: int = SCREEN_MEMBERS, epochs: int = SCREEN_EPOCHS, slack: float = SCREEN_SLACK,
                   seed: int | None = None, threads: int | None = None) -> Screen:
        """Distil a screen from this model on points it answers itself, no labels (:mod:`surrogate.screen`).

        Call it last: a new fit, threshold or verification margin drops the screen.

        Parameters
        ----------
        z_fit : array_like, shape (n, dim)
            Training points [coordinate units]: the more of them near the boundary, the more of the
            boundary's neighbourhood the screen answers.
        z_cal : array_like, shape (m, dim)
            Held-out points [coordinate units] that choose where the screen answers: wherever any of
            them lies beyond the model's sure answer, the screen does not answer (and ``slack`` beyond).
            They should be of the kind the screen will be asked about, near the boundary above all.
        groups : dict of str to bool array (m,), optional
            Named subsets of ``z_cal`` whose share the screen answers goes into its record.
        hidden, n_members, epochs : the screen's networks and training epochs.
        slack : float
            Widening of the interval the screen does not answer [log-odds] (:func:`surrogate.screen.sure_interval`).
        seed : int, optional
            Default this model's ``seed``.
        threads : int, optional
            torch threads while the screen trains (default the model's ``train_threads``).

        Returns
        -------
        Screen
            Also ``screen_``, used by :meth:`predict_proba`, :meth:`predict`, :meth:`screened` and
            :meth:`answer`, and saved with the model.
        """
        self._check_fitted()
        t_fit = self._points(z_fit, "z_fit", "ignore")
        t_cal = self._points(z_cal, "z_cal", "ignore")
        margin = getattr(self, "verify_margin_", None) or (0.0, 0.0)  # (0, 0) is always calibrated too
        p_fit = torch.from_numpy(self._model_proba(t_fit).astype(np.float32))
        scr = train_screen(self._screen_inputs(t_fit), p_fit, self._screen_inputs(t_cal), self._model_proba(t_cal),
                           self.decision_threshold, margin, hidden=hidden, n_members=n_members, epochs=epochs, slack=slack,
                           seed=int(self.seed if seed is None else seed), chunk=int(self.chunk_size),
                           threads=self.train_threads if threads is None else int(threads), cal_groups=groups)
        self.screen_ = scr
        self.metadata_["screen"] = scr.to_dict()
        return scr

