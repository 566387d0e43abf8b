"""`StabilitySurrogate.answer`: every figure of a query in one pass, and which stage gave it.

A query goes through up to three stages: the screens where one is sure (:mod:`surrogate.cascade`),
the model itself elsewhere, and with verification the solver where the model is unsure
(:mod:`surrogate.verify`).  :meth:`Answers.answer` runs each point through them once and returns
P(stable), the uncertainty, the answer and the stage together (what ``roa query`` writes), where
calling :meth:`~surrogate.StabilitySurrogate.stable_proba`, ``uncertainty`` and ``predict`` in turn
would run the stages three times.  A mixin of :class:`surrogate.StabilitySurrogate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .ensemble import entropy, mutual_information
from .verify import resolve_verifier, verified_labels

__all__ = ["Answers", "QueryAnswers", "STAGES", "UNCERTAINTY_KINDS", "uncertainty_of"]

#: The stages of an answer, by their code in :attr:`QueryAnswers.stage`.
STAGES = ("screen", "model", "solver")
#: The figures ``StabilitySurrogate.uncertainty`` and :meth:`Answers.answer` report.
UNCERTAINTY_KINDS = ("mutual_information", "std", "entropy")


def uncertainty_of(p: torch.Tensor, kind: str) -> np.ndarray:
    """The uncertainty ``kind`` of members' probabilities ``p (members, batch)``, float64 ``(batch,)``:
    ``"std"``, ``"entropy"`` or ``"mutual_information"`` (see ``StabilitySurrogate.uncertainty``)."""
    if kind == "std":
        return p.double().std(0, correction=0).numpy()
    if kind == "entropy":
        return entropy(p).numpy()
    return mutual_information(p).numpy()


@dataclass(frozen=True)
class QueryAnswers:
    """One query's figures, one entry per point.

    Attributes
    ----------
    p_stable : numpy.ndarray, float64
        P(stable) [-] of the stage that answered first (the screen's where it is sure).
    uncertainty : numpy.ndarray, float64
        That stage's members' uncertainty (the kind asked for; 0 where a one-member screen answered).
    stable : numpy.ndarray, bool
        The answer (True = stable), the solver's where verified.
    stage : numpy.ndarray, int8
        Who answered: 0 a screen (of the cascade), 1 the model, 2 the solver (:data:`STAGES`).
    steps : numpy.ndarray, int16, optional
        The look-ahead RK4 steps the network that answered read its point through: a screen's
        (0: the point itself), the model's all of them (where the solver answered too: it was
        asked after the model).
    """

    p_stable: np.ndarray
    uncertainty: np.ndarray
    stable: np.ndarray
    stage: np.ndarray
    steps: np.ndarray | None = None

    @property
    def verified(self) -> np.ndarray:
        """Bool: the answers the solver gave."""
        return self.stage == 2

    def counts(self) -> dict[str, int]:
        """Answers per stage, ``{"screen": ..., "model": ..., "solver": ...}``."""
        return {name: int((self.stage == code).sum()) for code, name in enumerate(STAGES)}


class Answers:
    """:meth:`answer` of a fitted estimator."""

    def answer(self, z, *, verify=None, margin=None, out_of_domain: str | None = None,
               kind: str = "mutual_information") -> QueryAnswers:
        """P(stable), uncertainty, answer and stage of each point, in one pass through the stages.

        Parameters
        ----------
        z : array_like or torch.Tensor, shape (dim,) or (batch, dim)
            Query points [coordinate units].
        verify : callable or bool, optional
            As for :meth:`predict`: the solver answers where the model is unsure.
        margin : float or (float, float), optional
            The unsure interval of ``verify`` (default ``verify_margin_``).
        out_of_domain : {"warn", "raise", "ignore"}, optional
            Overrides the constructor's policy for this call.
        kind : {"mutual_information", "std", "entropy"}
            The uncertainty reported (as for :meth:`uncertainty`).

        Returns
        -------
        QueryAnswers
            The answers are those of :meth:`predict` at the model's threshold (with ``verify``,
            verified), P(stable) that of :meth:`stable_proba` where no verification is asked.
        """
        if kind not in UNCERTAINTY_KINDS:
            raise ValueError(f"kind must be one of {UNCERTAINTY_KINDS}, got {kind!r}")
        self._check_fitted()
        thr = self.decision_threshold
        label_fn = resolve_verifier(verify, getattr(self, "label_fn_", None))
        m = (0.0, 0.0) if label_fn is None else self._verify_margin(margin)
        t = self._points(z, "z", out_of_domain)
        chunk = int(self.chunk_size)
        view = self._screen_for(thr, m)
        out = self._passage(t, view, lambda mp: uncertainty_of(mp, kind))
        p, u, rest = out.p, out.uncertainty, out.rest
        sure = ~rest
        if rest.any():
            mp = self.members_.member_proba(out.inputs, chunk)
            p[rest] = mp.mean(0).numpy().astype(np.float64)  # mean_proba's figure, from the same members
            u[rest] = uncertainty_of(mp, kind)
        stage = np.where(sure, 0, 1).astype(np.int8)
        screen_steps = np.array([*(view[0].steps if view else ()), self._inputs().total], dtype=np.int16)
        steps = screen_steps[out.screen]  # -1, no screen: the last entry, the model's
        if label_fn is None:
            return QueryAnswers(p, u, p >= thr, stage, steps)
        stable, verified = verified_labels(p, t.numpy(), thr, m, label_fn)
        stage[verified] = 2
        return QueryAnswers(p, u, stable, stage, steps)
