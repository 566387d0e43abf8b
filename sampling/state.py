"""What an active-learning run carries from round to round, as one value.

:class:`LearnerState` holds everything the rounds need and change: the round number and the
labels used, the labelled points and where each came from, the reverse-time seeds, the
validation sets, the model, the history, the best band accuracy and the rounds without
improvement, the budget and the uniform baseline's points.  The round store
(:class:`sampling.checkpoint.RoundStore`) writes it whole after every round and reads it back
whole, so a resumed run continues with exactly the values an uninterrupted one would have.
Each round draws its random numbers from ``(seed, round)``, so no generator state is carried.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .evaluation import TestSet
from .seeding import SurfaceSeeds
from .store import STORE_SOURCES

__all__ = ["History", "LearnerState", "SOURCES"]

#: Codes of ``LearnerState.source``: how each training point was made (the store's codes,
#: :data:`sampling.store.STORE_SOURCES`, of the training sources).
SOURCES = {k: STORE_SOURCES[k] for k in ("uniform", "reverse", "acquired", "along")}


@dataclass
class History:
    """Per-round record of an active-learning run (and of its uniform baseline, if any).

    Attributes
    ----------
    rounds : list of dict
        ``round``, ``labels_used``, ``n_points``, ``n_stable``, ``val_uniform`` and ``val_band``
        (accuracy and both error kinds), ``label_seconds``, ``train_seconds``,
        ``reverse_runs``.
    baseline : list of dict
        The same figures for a surrogate trained on uniform random points at the same label
        counts.
    stopped : str
        Why the loop ended.
    final_fit : bool
        Whether the longer final fit (``final_epochs``) has run; its record is the last round's.
    """

    rounds: list = field(default_factory=list)
    baseline: list = field(default_factory=list)
    stopped: str = ""
    final_fit: bool = False

    def to_dict(self) -> dict:
        return {"rounds": self.rounds, "baseline": self.baseline, "stopped": self.stopped,
                "final_fit": self.final_fit}

    @classmethod
    def from_dict(cls, d: dict) -> "History":
        return cls(list(d.get("rounds", [])), list(d.get("baseline", [])), d.get("stopped", ""),
                   bool(d.get("final_fit", False)))


@dataclass
class LearnerState:
    """The state of an active-learning run after a finished round.

    Attributes
    ----------
    round : int
        The last finished round (0: the initial design).
    labels_used : int
        Training trajectories simulated so far (forward labels + reverse runs).
    label_budget : int
        The budget the run was started with.
    z : numpy.ndarray, shape (n, dim)
        Labelled training points [coordinate units].
    y : numpy.ndarray of bool, shape (n,)
        Their labels (True = stable).
    source : numpy.ndarray of int8, shape (n,)
        How each point was made (:data:`SOURCES`).
    seeds : SurfaceSeeds
        The reverse-time runs so far (directions, end points, representative points).
    validation : dict of str to TestSet
        ``"uniform"`` and ``"band"``, labelled once at the start.
    model : StabilitySurrogate
        The current model.
    history : History
    best : float
        Best band validation accuracy so far [-].
    stale : int
        Rounds since it last improved.
    base_z, base_y : numpy.ndarray
        Points and labels of the uniform baseline (empty without one).
    """

    round: int
    labels_used: int
    label_budget: int
    z: np.ndarray
    y: np.ndarray
    source: np.ndarray
    seeds: SurfaceSeeds
    validation: dict
    model: object
    history: History
    best: float
    stale: int
    base_z: np.ndarray
    base_y: np.ndarray

    def add(self, z: np.ndarray, y: np.ndarray, source: str) -> None:
        """Append labelled points made by ``source`` (a key of :data:`SOURCES`)."""
        self.z = np.vstack([self.z, z])
        self.y = np.concatenate([self.y, y])
        self.source = np.concatenate([self.source, np.full(len(z), SOURCES[source], np.int8)])

    def replay_sample(self, n_before: int, replay: float | None, rng: np.random.Generator):
        """``(z, y)`` a round's warm fit trains on: all points (``replay`` None), or the points from
        row ``n_before`` on (the round's) and at most ``replay`` times as many earlier ones drawn by ``rng``."""
        if replay is None or n_before == 0:
            return self.z, self.y
        k = min(n_before, int(np.ceil(replay * (len(self.z) - n_before))))
        rows = np.concatenate([np.sort(rng.choice(n_before, size=k, replace=False)), np.arange(n_before, len(self.z))])
        return self.z[rows], self.y[rows]

    # ------------------------------------------------------------------ files
    def to_files(self) -> tuple[dict, dict]:
        """``(meta, arrays)``: the JSON-able part and the arrays of the state (the model apart)."""
        val = self.validation
        arrays = {
            "z": self.z, "y": self.y, "source": self.source,
            "seed_s": self.seeds.s, "seed_end": self.seeds.end, "seed_rep": self.seeds.rep,
            "val_uniform_z": val["uniform"].z, "val_uniform_y": val["uniform"].y,
            "val_band_z": val["band"].z, "val_band_y": val["band"].y,
            "base_z": self.base_z, "base_y": self.base_y,
        }
        meta = {
            "round": self.round, "labels_used": int(self.labels_used), "n_points": int(len(self.z)),
            "best": self.best, "stale": self.stale, "label_budget": self.label_budget,
            "history": self.history.to_dict(), "val_labels": {k: v.labels_used for k, v in val.items()},
        }
        return meta, arrays

    @classmethod
    def from_files(cls, meta: dict, arrays: dict, model, scale) -> "LearnerState":
        """The state :meth:`to_files` wrote, with its ``model`` (loaded by the caller).

        ``scale`` is the domain box's width [coordinate units], the metric of the seeds.
        """
        dim = arrays["z"].shape[1]
        seeds = SurfaceSeeds(dim, scale)
        seeds.add(arrays["seed_s"], arrays["seed_end"], rep=arrays["seed_rep"])
        val = {k: TestSet(arrays[f"val_{k}_z"], arrays[f"val_{k}_y"].astype(bool), k, int(meta["val_labels"][k]))
               for k in ("uniform", "band")}
        return cls(
            round=int(meta["round"]), labels_used=int(meta["labels_used"]),
            label_budget=int(meta.get("label_budget", 0)), z=arrays["z"], y=arrays["y"].astype(bool),
            source=arrays["source"], seeds=seeds, validation=val, model=model,
            history=History.from_dict(meta["history"]), best=float(meta["best"]), stale=int(meta["stale"]),
            base_z=arrays.get("base_z", np.zeros((0, dim))),
            base_y=arrays.get("base_y", np.zeros(0, bool)).astype(bool),
        )
