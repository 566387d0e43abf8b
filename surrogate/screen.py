"""A screen: a small network on the point itself (or part way along the model's look ahead) that answers
for a model wherever it is sure.

A model that reads each point through a look ahead (its system's flow, tens of RK4 steps per
query) is right near the boundary and slow everywhere.  Most of a domain box lies far from the
boundary, where a network on the plain point already knows the answer.  The screen is such a
network, the first stage of a cascade (:mod:`surrogate.cascade`; later screens read the state after
some of the look ahead's steps): a small ensemble distilled from the model (its *teacher*) on
points the teacher answers, without a simulation.  Where the screen is sure it answers; the
model answers the rest; with verification the solver answers where the model is unsure.

How the screen's answers stay the model's
-----------------------------------------
At its threshold ``thr`` with verification margin ``(below, above)`` the model's answer ``p``
falls in one of three classes: *sure stable* (``p >= thr + above``), *sure unstable*
(``p <= thr - below`` and ``p < thr``), and *unsure* (verification sends it to the solver);
without verification the margin is ``(0, 0)``.  The screen's scores are its members' largest and
smallest logit.  An :class:`Interval` ``(lo, hi)`` per margin comes from held-out points the
teacher answers (:func:`sure_interval`): the screen answers stable where every member's logit
exceeds ``hi``, which lies ``slack`` above the score of every held-out point the teacher does not
call sure stable; and unstable where every member's logit is below ``lo``, which lies ``slack``
below the score of every held-out point the teacher does not call sure unstable but the surest
:data:`SCREEN_MAX_DISAGREE` of them among those the teacher itself is unsure of (the cautious
error, where the model does not know; a lone unsure teacher answer far from the states it was
trained on would otherwise close that side).  There the screen returns the sigmoid of its
logit held on its side of the model's unsure interval, so that ``p >= thr`` and verification's
unsure test read the screen's P as they read the model's.

So wherever the model is sure, the screen's answer is the model's on every held-out point; where
the model is unsure (where verification asks the solver), the screen may answer unstable on at most
that share of them.  The intervals hold
for the threshold they were chosen for (:attr:`Screen.threshold`) and margins no wider than their
own; :class:`surrogate.StabilitySurrogate` drops its screen when its threshold or margin changes,
and asks the model itself for other thresholds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import torch

from .ensemble import MLPEnsemble, train_ensemble

__all__ = ["Screen", "Interval", "sure_interval", "train_screen", "SCREEN_HIDDEN", "SCREEN_MEMBERS",
           "SCREEN_EPOCHS", "SCREEN_SLACK", "SCREEN_MAX_DISAGREE"]

#: Hidden widths of the screen's members (``benchmarks/bench_query.py``).
SCREEN_HIDDEN = (64, 64)
#: Members of the screen.
SCREEN_MEMBERS = 1
#: Training epochs of the screen.
SCREEN_EPOCHS = 60
#: Widening of the screen's interval beyond the surest held-out disagreement, in log-odds [-].
SCREEN_SLACK = 2.0
#: Share of held-out points the screen may answer unstable though the model is unsure of them.
SCREEN_MAX_DISAGREE = 1e-4


@dataclass(frozen=True)
class Interval:
    """Where a screen answers for a model with one verification margin.

    Attributes
    ----------
    margin : (float, float)
        The model's verification margin ``(below, above)`` [-] it was chosen for; ``(0, 0)`` for
        answers without verification.
    lo, hi : float
        [log-odds]: the screen answers unstable where every member's logit is below ``lo``, stable
        where every one is above ``hi`` (``-inf`` / ``+inf``: that side never).
    answered : float
        Share of the held-out points it answers [-].
    """

    margin: tuple[float, float]
    lo: float
    hi: float
    answered: float = 0.0

    def __post_init__(self) -> None:
        if math.isnan(self.lo) or math.isnan(self.hi) or self.lo > self.hi:
            raise ValueError(f"a screen's interval must be (lo, hi) with lo <= hi, got {(self.lo, self.hi)!r}")

    def covers(self, margin: tuple[float, float]) -> bool:
        """Whether its answers hold for verification with ``margin`` (no wider than its own)."""
        return margin[0] <= self.margin[0] and margin[1] <= self.margin[1]

    def sure(self, s: torch.Tensor) -> torch.Tensor:
        """Bool mask of the scores ``s`` (:meth:`Screen.scores`) it answers."""
        return (s[0] < self.lo) | (s[1] > self.hi)

    def proba(self, s: torch.Tensor, threshold: float) -> np.ndarray:
        """P(stable) float64 of sure scores ``s``: the sigmoid of the members' logit nearest the threshold,
        held on its side of the model's unsure interval (at least ``thr + above`` for stable, at most
        ``thr - below`` and below ``thr`` for unstable)."""
        below, above = self.margin
        p_unstable = threshold - below if below > 0 else float(np.nextafter(threshold, -np.inf))
        stable = s[1] > self.hi
        p = torch.sigmoid(torch.where(stable, s[1], s[0]).double())
        return torch.where(stable, p.clamp_min(threshold + above), p.clamp_max(p_unstable)).numpy()

    def to_dict(self) -> dict:
        return {"margin": list(self.margin), "lo": _json_float(self.lo), "hi": _json_float(self.hi),
                "answered": self.answered}


class Screen:
    """A distilled first stage: members on the plain point and the intervals outside which they answer.

    Parameters
    ----------
    members : MLPEnsemble
        Networks on the point scaled to ``[-1, 1]`` (the domain box, no look ahead).
    threshold : float
        The model's threshold the intervals were chosen for [-].
    intervals : sequence of Interval
        One per verification margin, ``(0, 0)`` (answers without verification) among them.
    record : dict
        JSON-able account of its training and calibration (saved with the model).
    steps : int
        The model's look-ahead RK4 steps its inputs have taken: 0, the plain point (the box mapped to
        ``[-1, 1]``); else the integration state after that many of them, scaled as the model scales
        its own (:mod:`surrogate.cascade`).
    """

    def __init__(self, members: MLPEnsemble, threshold: float, intervals, record: dict | None = None,
                 steps: int = 0) -> None:
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"a screen's look-ahead steps must be an integer >= 0, got {steps!r}")
        self.members, self.threshold = members, float(threshold)
        self.intervals = tuple(sorted(intervals, key=lambda iv: iv.margin))
        self.record = dict(record or {})
        self.steps = int(steps)

    def interval(self, threshold: float, margin: tuple[float, float]) -> Interval | None:
        """The interval whose answers are the model's at ``threshold`` with verification ``margin``
        (the narrowest that covers it), None where none is (another threshold, a wider margin)."""
        if float(threshold) != self.threshold:
            return None
        fits = [iv for iv in self.intervals if iv.covers(margin)]
        return min(fits, key=lambda iv: iv.margin[0] + iv.margin[1]) if fits else None

    def scores(self, x: torch.Tensor, chunk: int) -> torch.Tensor:
        """The scores ``(2, batch)`` float32 [log-odds] of the screen's float32 inputs ``x``: the members'
        largest logit (row 0, read against ``lo``) and their smallest (row 1, against ``hi``)."""
        n = x.shape[0]
        out = torch.empty(2, n, dtype=torch.float32)
        with torch.inference_mode():
            for i in range(0, n, chunk):
                logits = self.members._chunk_logits(x[i:i + chunk])
                torch.amax(logits, 0, out=out[0, i:i + chunk])
                torch.amin(logits, 0, out=out[1, i:i + chunk])
        return out

    def member_proba(self, x: torch.Tensor, chunk: int) -> torch.Tensor:
        """Each member's P(stable) ``(n_members, batch)`` float32."""
        return self.members.member_proba(x, chunk)

    # ------------------------------------------------------------------ file
    def to_dict(self) -> dict:
        """The JSON-able description (the weights go separately: :meth:`tensors`)."""
        ens = self.members
        return {"hidden": list(ens.hidden), "n_members": ens.n_members, "activation": ens.activation,
                "n_in": ens.n_in, "threshold": self.threshold, "steps": self.steps,
                "intervals": [iv.to_dict() for iv in self.intervals], "record": self.record}

    def tensors(self) -> dict[str, torch.Tensor]:
        return self.members.tensors()

    @classmethod
    def from_parts(cls, meta: dict, tensors: dict[str, torch.Tensor]) -> "Screen":
        """The screen :meth:`to_dict` and :meth:`tensors` describe."""
        members = MLPEnsemble.from_tensors(tensors, meta["activation"])
        if members.n_in != int(meta["n_in"]) or list(members.hidden) != list(meta["hidden"]):
            raise ValueError("the screen's weights do not match its description")
        intervals = [Interval((float(d["margin"][0]), float(d["margin"][1])), float(d["lo"]), float(d["hi"]),
                              float(d.get("answered", 0.0))) for d in meta["intervals"]]
        if not intervals:
            raise ValueError("a screen needs at least one interval")
        return cls(members, float(meta["threshold"]), intervals, meta.get("record"), int(meta.get("steps", 0)))

    def __repr__(self) -> str:
        ens = self.members
        ivs = ", ".join(f"margin {iv.margin[0]:.3g}/{iv.margin[1]:.3g}: s < {iv.lo:.3g} or s > {iv.hi:.3g}"
                        for iv in self.intervals)
        on = "the point" if not self.steps else f"the state after {self.steps} look-ahead steps"
        return f"Screen({ens.n_members} x {ens.hidden} {ens.activation} on {on}, threshold {self.threshold:g}; {ivs})"


def _json_float(v: float):
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def _logit(p: float) -> float:
    if p <= 0.0:
        return -math.inf
    if p >= 1.0:
        return math.inf
    return math.log(p / (1.0 - p))


def sure_interval(s, p, threshold: float, margin: tuple[float, float], slack: float,
                  max_disagree: float = 0.0, unsure: tuple[float, float] | None = None) -> tuple[float, float]:
    """The screen's interval ``(lo, hi)`` [log-odds] from held-out scores ``s`` and the teacher's ``p``.

    A held-out point *disagrees* where the screen answers and the teacher is not sure of that
    answer.  On the stable side none may: ``hi`` lies ``slack`` above the largest score of the
    points the teacher does not call sure stable (``p < thr + above``).  On the unstable side ``lo``
    lies ``slack`` below the smallest score of the points the teacher does not call sure unstable,
    but for at most ``k = floor(max_disagree * n)`` of the ``n`` points, the surest such, and only
    points the teacher itself is unsure of (within the ``unsure`` margin around ``thr``: those its
    verification sends to the solver).  Such a point is answered unstable where the model does not
    know the answer, the cautious error; and a lone unsure teacher answer far from any state it was
    trained on would otherwise close the whole side.  Each edge is then held beyond the logit of its
    end of the teacher's unsure interval (so that the P the screen returns lies there).  A side
    with no sure point of the teacher, or none that is not, answers nothing (an infinite edge): a
    held-out set without one class shows nothing of where it begins.

    Parameters
    ----------
    s : array_like, shape (2, n)
        The screen's scores [log-odds] of held-out points (:meth:`Screen.scores`).
    p : array_like, shape (n,)
        The teacher's P(stable) of the same points [-].
    threshold : float
        The teacher's threshold [-].
    margin : (float, float)
        The margin ``(below, above)`` [-] the interval is for: ``(0, 0)`` for answers without
        verification, else the verification margin.
    slack : float
        Widening of both edges [log-odds], >= 0.
    max_disagree : float
        Share of the held-out points the screen may answer unstable though the teacher is unsure
        of them, in ``[0, 1)``.
    unsure : (float, float), optional
        The teacher's verification margin, which says where it is unsure (default ``margin``).

    Returns
    -------
    (float, float)
    """
    s = np.asarray(s, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64).reshape(-1)
    if s.shape != (2, p.size) or p.size == 0 or not (np.all(np.isfinite(s)) and np.all(np.isfinite(p))):
        raise ValueError(f"s must be (2, n) and p (n,) finite numbers, n > 0; got shapes {s.shape} and {p.shape}")
    if not (math.isfinite(float(slack)) and float(slack) >= 0):
        raise ValueError(f"slack must be a finite number >= 0 [log-odds], got {slack!r}")
    if not 0.0 <= float(max_disagree) < 1.0:
        raise ValueError(f"max_disagree must lie in [0, 1), got {max_disagree!r}")
    thr = float(threshold)
    below, above = (float(v) for v in margin)
    u_below, u_above = (below, above) if unsure is None else (float(unsure[0]), float(unsure[1]))
    sure_stable = p >= thr + above
    sure_unstable = (p <= thr - below) & (p < thr)
    edge_hi, edge_lo = _logit(thr + above), (_logit(thr - below) if below > 0 else _logit(thr))
    if not sure_stable.any() or sure_stable.all():
        hi = math.inf
    else:
        hi = max(float(s[1, ~sure_stable].max()) + float(slack), edge_hi)
    if not sure_unstable.any() or sure_unstable.all():
        lo = -math.inf
    else:
        order = np.argsort(s[0, ~sure_unstable], kind="stable")
        scores = s[0, ~sure_unstable][order]
        pp = p[~sure_unstable][order]
        droppable = (pp > thr - u_below) & (pp < thr + u_above)  # the teacher is unsure of these
        k = int(np.floor(float(max_disagree) * p.size))
        first = 0
        while first < min(k, scores.size) and droppable[first]:  # skip only the surest unsure ones
            first += 1
        lo = edge_lo if first >= scores.size else min(float(scores[first]) - float(slack), edge_lo)
    return lo, max(lo, hi)


def train_screen(x_fit: torch.Tensor, p_fit: torch.Tensor, x_cal: torch.Tensor, p_cal: np.ndarray,
                 threshold: float, margin: tuple[float, float], *, hidden=SCREEN_HIDDEN,
                 n_members: int = SCREEN_MEMBERS, activation: str = "silu", epochs: int = SCREEN_EPOCHS,
                 lr: float = 1e-2, batch_size: int = 1024, slack: float = SCREEN_SLACK, seed: int = 0,
                 max_disagree: float = SCREEN_MAX_DISAGREE, chunk: int = 16384, threads: int | None = 1,
                 cal_groups: dict | None = None, steps: int = 0) -> Screen:
    """Distil a :class:`Screen` from a teacher's P(stable) and choose its interval.

    Parameters
    ----------
    x_fit : torch.Tensor, shape (n, n_in), float32
        The screen's inputs of the training points (the point scaled to ``[-1, 1]``).
    p_fit : torch.Tensor, shape (n,), float32
        The teacher's P(stable) there [-], the soft targets of binary cross-entropy.
    x_cal, p_cal : shape (m, n_in) and (m,)
        The same of held-out points, for :func:`sure_interval` only.
    threshold, margin
        The teacher's threshold and verification margin ``(below, above)`` [-].
    hidden, n_members, activation, epochs, lr, batch_size
        The screen's networks and schedule (:func:`surrogate.ensemble.train_ensemble`, no bootstrap).
    slack, max_disagree : float
        :func:`sure_interval`'s widening [log-odds] and share of disagreements left.
    seed : int
        Initial weights and batch order.
    chunk : int
        Points per inference chunk.
    threads : int or None
        torch threads while training.
    cal_groups : dict of str to bool array, optional
        Named subsets of the held-out points (e.g. ``"band"``, ``"uniform"``) whose share the
        screen answers goes into the record.
    steps : int
        The look-ahead steps its inputs have taken (:attr:`Screen.steps`; 0: the plain point).

    Returns
    -------
    Screen
    """
    members = MLPEnsemble(x_fit.shape[1], tuple(hidden), int(n_members), activation, seed=int(seed))
    history = train_ensemble(members, x_fit, p_fit.to(torch.float32), epochs=int(epochs), lr=float(lr),
                             batch_size=int(batch_size), bootstrap=False, seed=int(seed) + 7, threads=threads)
    s = Screen(members, threshold, ()).scores(x_cal, chunk)
    intervals = []
    for m in dict.fromkeys([(0.0, 0.0), (float(margin[0]), float(margin[1]))]):
        iv = Interval(m, *sure_interval(s.numpy(), p_cal, threshold, m, slack, max_disagree, unsure=margin))
        intervals.append(replace(iv, answered=float(iv.sure(s).float().mean())))
    record = {"n_fit": int(x_fit.shape[0]), "n_calibration": int(x_cal.shape[0]), "slack": float(slack),
              "max_disagree": float(max_disagree), "epochs": int(history["epochs"]),
              "seconds": round(float(history["seconds"]), 3), "final_loss": float(history["train_loss"][-1])}
    plain = intervals[0].sure(s).numpy()
    for name, mask in (cal_groups or {}).items():
        mask = np.asarray(mask, dtype=bool)
        if mask.any():
            record[f"answered_{name}"] = float(plain[mask].mean())  # without verification
    return Screen(members, threshold, intervals, record, steps)
