"""The cascade of a model's answers: screens on the point and part way along its look ahead, then the model.

A model that reads each point through a look ahead (``lookahead_steps`` RK4 steps of its system's
flow, :meth:`solvers.ODESystem.lookahead_state`) is right near the boundary, and the look ahead is
nearly all of its cost.  Far from the boundary a network on the plain point already knows the
model's answer (the first screen, :mod:`surrogate.screen`); nearer, the state after a few of the
steps already shows where the flow goes.  A :class:`Cascade` is a sequence of screens, each
distilled from the model on the state after its own number of steps (0: the point itself), in
the order of their steps.  A query runs (:func:`through`):

1. the first screen on every point; where it is sure, it answers;
2. the look ahead on the rest, stopped at each later screen's steps: that screen answers where it
   is sure, and only the rows it is unsure of go on;
3. the model, on the state after the whole look ahead, answers the rows no screen was sure of.

The steps are taken in parts by the system (``lookahead_advance``), the same arithmetic as one
call, so the rows that reach the model are read as the model alone reads them.  Each screen's
interval is calibrated on every held-out point (:func:`surrogate.screen.sure_interval`), so on each
of them every screen that answers gives the model's answer; a stage that does not answer a point
costs its network only.  Where the rows are near the boundary the look ahead's later steps are
paid by fewer of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .screen import Interval, Screen

__all__ = ["Cascade", "Passage", "through"]


class Cascade:
    """Screens that answer for a model in the order of their look-ahead steps.

    Parameters
    ----------
    screens : sequence of Screen
        At least one, of distinct :attr:`Screen.steps`, all for one threshold.
    record : dict, optional
        JSON-able account of the cascade on its held-out points (saved with the model).
    """

    def __init__(self, screens, record: dict | None = None) -> None:
        screens = tuple(sorted(screens, key=lambda s: s.steps))
        if not screens:
            raise ValueError("a cascade needs at least one screen")
        steps = [s.steps for s in screens]
        if len(set(steps)) != len(steps):
            raise ValueError(f"a cascade's screens must read the look ahead at distinct steps, got {steps}")
        if len({s.threshold for s in screens}) != 1:
            raise ValueError(f"a cascade's screens must be for one threshold, got {[s.threshold for s in screens]}")
        self.screens = screens
        self.record = dict(record or {})

    @property
    def threshold(self) -> float:
        """The model's threshold the screens' intervals were chosen for [-]."""
        return self.screens[0].threshold

    @property
    def steps(self) -> tuple[int, ...]:
        """Each screen's look-ahead steps, in order."""
        return tuple(s.steps for s in self.screens)

    def intervals(self, threshold: float, margin: tuple[float, float]) -> tuple[Interval, ...] | None:
        """Each screen's interval for answers at ``threshold`` with verification ``margin``
        (:meth:`Screen.interval`); None where one of them has none."""
        ivs = tuple(s.interval(threshold, margin) for s in self.screens)
        return None if any(iv is None for iv in ivs) else ivs

    # ------------------------------------------------------------------ file
    def to_dict(self) -> dict:
        """The JSON-able description (the weights go separately: :meth:`tensors`)."""
        return {"stages": [s.to_dict() for s in self.screens], "record": self.record}

    def tensors(self) -> dict[str, torch.Tensor]:
        """Every screen's weights, screen ``k``'s names prefixed ``"k."``."""
        return {f"{k}.{name}": v for k, s in enumerate(self.screens) for name, v in s.tensors().items()}

    @classmethod
    def from_parts(cls, meta: dict, tensors: dict[str, torch.Tensor]) -> "Cascade":
        """The cascade :meth:`to_dict` and :meth:`tensors` describe; a lone screen's description (files
        written before cascades) is a cascade of that screen."""
        if "stages" not in meta:
            return cls([Screen.from_parts(meta, tensors)])
        stages = meta["stages"]
        if not isinstance(stages, list) or not stages:
            raise ValueError("a cascade's description needs a non-empty list of stages")
        screens = []
        for k, d in enumerate(stages):
            pre = f"{k}."
            screens.append(Screen.from_parts(d, {n[len(pre):]: v for n, v in tensors.items() if n.startswith(pre)}))
        known = {f"{k}." for k in range(len(stages))}
        if any(n.split(".", 1)[0] + "." not in known for n in tensors):
            raise ValueError("the cascade's weights name a screen its description does not have")
        return cls(screens, meta.get("record"))

    def __repr__(self) -> str:
        return "Cascade(" + "; ".join(repr(s) for s in self.screens) + ")"


@dataclass(frozen=True)
class Passage:
    """Where a query's points left a cascade.

    Attributes
    ----------
    p : numpy.ndarray, float64, shape (n,)
        P(stable) [-] where a screen answered (NaN elsewhere).
    screen : numpy.ndarray, int8, shape (n,)
        The index of the screen that answered, -1 where none did (the model answers).
    uncertainty : numpy.ndarray, float64, shape (n,), or None
        With ``uncertainty`` given: the answering screen's members' uncertainty (0 for a one-member screen and
        where no screen answered).
    inputs : torch.Tensor, float32, shape (n_rest, n_in)
        The model's inputs of the rows no screen answered, in their order (the state after the
        whole look ahead).
    """

    p: np.ndarray
    screen: np.ndarray
    uncertainty: np.ndarray | None
    inputs: torch.Tensor

    @property
    def rest(self) -> np.ndarray:
        """Bool ``(n,)``: the rows the model answers."""
        return self.screen < 0


def through(cascade: Cascade | None, intervals, t: torch.Tensor, feed, chunk: int, uncertainty=None,
            model: bool = True) -> Passage:
    """Run the points ``t`` through ``cascade`` with ``intervals`` (:meth:`Cascade.intervals`), stage by stage.

    Parameters
    ----------
    cascade : Cascade or None
        None (or ``intervals`` None): no screen answers; the model's inputs of every row.
    t : torch.Tensor, shape (n, dim), float64
        Validated query points [coordinate units].
    feed : surrogate.domain.Inputs
        The model's inputs: of the plain point, and along and after its look ahead.
    chunk : int
        Points per inference chunk.
    uncertainty : callable, optional
        ``uncertainty(member_p) -> (batch,) float64`` of a screen's members' probabilities, for the
        rows a screen of several members answers.
    model : bool
        Also the model's inputs of the rows no screen answers (False: the screens' answers only, an
        empty :attr:`Passage.inputs`).
    """
    n = t.shape[0]
    p = np.full(n, np.nan)
    who = np.full(n, -1, dtype=np.int8)
    unc = None if uncertainty is None else np.zeros(n)
    rows = torch.arange(n)
    state = None  # the look ahead of the rows still unanswered, once begun
    for k, (scr, iv) in enumerate(zip(cascade.screens, intervals) if cascade is not None and intervals else ()):
        if not len(rows):
            break
        if scr.steps == 0:
            x = feed.plain(t[rows])
        else:
            state = feed.advance(feed.begin(t[rows]) if state is None else state, scr.steps)
            x = feed.at(state.x)
        s = scr.scores(x, chunk)
        sure = iv.sure(s)
        if bool(sure.any()):
            idx = rows[sure].numpy()
            p[idx] = iv.proba(s[:, sure], scr.threshold)
            who[idx] = k
            if unc is not None and scr.members.n_members > 1:
                unc[idx] = uncertainty(scr.member_proba(x[sure], chunk))
            keep = ~sure
            rows = rows[keep]
            state = None if state is None else state.take(keep)
    if not len(rows) or not model:
        return Passage(p, who, unc, torch.zeros((0, 0), dtype=torch.float32))
    if feed.lookahead is None:
        return Passage(p, who, unc, feed.model(t[rows]))
    state = feed.advance(feed.begin(t[rows]) if state is None else state, feed.total)
    return Passage(p, who, unc, feed.at(state.x, feed.octaves))
