"""`StabilitySurrogate`'s calibration: its threshold, its verification margin and its screens.

Each is chosen on held-out points after a fit and saved with the model; a new fit drops all
three, a new threshold the margin and the screen, a new margin the screen (each was chosen for
what came before it).  A mixin of :class:`surrogate.StabilitySurrogate`, apart only to keep one
module one sitting's read.
"""

from __future__ import annotations

import numpy as np
import torch

from .cascade import Cascade
from .screen import SCREEN_EPOCHS, SCREEN_HIDDEN, SCREEN_MEMBERS, SCREEN_SLACK, train_screen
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
        p = self.stable_proba(z_val, screen=False)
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
        p = self.stable_proba(z_val, screen=False)
        self.verify_margin_ = verification_margin(p, y_val, self.decision_threshold, max_error, slack)
        self.metadata_["verify_margin"] = list(self.verify_margin_)
        self._drop_screen()  # chosen for the old margin
        return self.verify_margin_

    def fit_screen(self, z_fit, z_cal, *, steps=(0,), groups: dict | None = None,
                   hidden: tuple[int, ...] = SCREEN_HIDDEN, n_members: int = SCREEN_MEMBERS,
                   epochs: int = SCREEN_EPOCHS, slack: float = SCREEN_SLACK, seed: int | None = None,
                   threads: int | None = None) -> Cascade:
        """Distil a cascade of screens from this model on points it answers itself, no labels
        (:mod:`surrogate.cascade`, :mod:`surrogate.screen`).

        Call it last: a new fit, threshold or verification margin drops the screens.

        Parameters
        ----------
        z_fit : array_like, shape (n, dim)
            Training points [coordinate units]: the more of them near the boundary, the more of the
            boundary's neighbourhood the screens answer.
        z_cal : array_like, shape (m, dim)
            Held-out points [coordinate units] that choose where each screen answers: wherever any of
            them lies beyond the model's sure answer, the screen does not answer (and ``slack`` beyond).
            They should be of the kind the screens will be asked about, near the boundary above all.
        steps : sequence of int
            One screen per entry, on the state after that many of the look ahead's RK4 steps (0: the
            plain point; every other entry needs a look ahead and lies short of its end).
        groups : dict of str to bool array (m,), optional
            Named subsets of ``z_cal`` whose share each screen, and the cascade, answers goes into the records.
        hidden, n_members, epochs : each screen's networks and training epochs.
        slack : float
            Widening of the interval a screen does not answer [log-odds] (:func:`surrogate.screen.sure_interval`).
        seed : int, optional
            Default this model's ``seed`` (screen ``k`` takes ``seed + k``).
        threads : int, optional
            torch threads while the screens train (default the model's ``train_threads``).

        Returns
        -------
        Cascade
            Also ``screen_``, used by :meth:`stable_proba`, :meth:`predict`, :meth:`screened` and
            :meth:`answer`, and saved with the model.
        """
        self._check_fitted()
        steps = self._screen_steps(steps)
        t_fit = self._points(z_fit, "z_fit", "ignore")
        t_cal = self._points(z_cal, "z_cal", "ignore")
        margin = getattr(self, "verify_margin_", None) or (0.0, 0.0)  # (0, 0) is always calibrated too
        x_fit, p_fit = self._along(t_fit, steps)
        x_cal, p_cal = self._along(t_cal, steps)
        seed = int(self.seed if seed is None else seed)
        p_fit = torch.from_numpy(p_fit.astype(np.float32))  # every screen's soft targets
        screens = [train_screen(x_fit[s], p_fit, x_cal[s], p_cal,
                                self.decision_threshold, margin, hidden=hidden, n_members=n_members, epochs=epochs,
                                slack=slack, seed=seed + k, chunk=int(self.chunk_size),
                                threads=self.train_threads if threads is None else int(threads), cal_groups=groups,
                                steps=s) for k, s in enumerate(steps)]
        cascade = Cascade(screens, _cascade_record(screens, [x_cal[s] for s in steps], groups, int(self.chunk_size)))
        self.screen_ = cascade
        self.metadata_["screen"] = cascade.to_dict()
        return cascade

    def _screen_steps(self, steps) -> tuple[int, ...]:
        """``steps`` of :meth:`fit_screen`, checked: distinct integers from 0, short of the look ahead's end."""
        vals = list(steps) if isinstance(steps, (list, tuple)) else None
        if not vals or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) for s in vals) \
                or len(set(vals)) != len(vals):
            raise ValueError(f"steps must be a non-empty list of distinct look-ahead step counts (integers), got {steps!r}")
        out = tuple(sorted(int(s) for s in vals))
        total = self._inputs().total
        if out[0] < 0 or (out[-1] > 0 and out[-1] >= max(total, 1)):
            raise ValueError(f"steps must be integers from 0 up to, not including, the look ahead's {total} steps "
                             f"(only 0 without a look ahead), got {list(steps)!r}")
        return out

    def _along(self, t: torch.Tensor, steps: tuple[int, ...]) -> tuple[dict, np.ndarray]:
        """Each screen's float32 inputs of the points ``t`` (``{steps: inputs}``) and the model's P(stable),
        in one pass along the look ahead."""
        feed, out = self._inputs(), {}
        if 0 in steps:
            out[0] = feed.plain(t)
        if feed.lookahead is None:
            return out, self._model_proba(t)
        state = feed.begin(t)
        for s in (s for s in steps if s):
            state = feed.advance(state, s)
            out[s] = feed.at(state.x)
        x = feed.at(feed.advance(state, feed.total).x, feed.octaves)
        return out, self.members_.mean_proba(x, int(self.chunk_size)).numpy().astype(np.float64)


def _cascade_record(screens, x_cal, groups: dict | None, chunk: int) -> dict:
    """The share of each group of held-out points the cascade answers without verification, in all and by
    the screen that answers first (``"by_steps"``)."""
    first = np.full(len(x_cal[0]), -1)
    for k, (scr, x) in enumerate(zip(screens, x_cal)):
        sure = scr.intervals[0].sure(scr.scores(x, chunk)).numpy() & (first < 0)  # margin (0, 0) sorts first
        first[sure] = k
    record = {"by_steps": {}}
    for name, mask in (groups or {}).items():
        mask = np.asarray(mask, dtype=bool)
        if mask.any():
            record[f"answered_{name}"] = float((first[mask] >= 0).mean())
            for k, scr in enumerate(screens):
                record["by_steps"].setdefault(str(scr.steps), {})[f"answered_{name}"] = float((first[mask] == k).mean())
    return record
