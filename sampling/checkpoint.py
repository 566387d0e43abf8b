"""Round checkpoints: a killed run resumes with no labels lost, no corrupt file (writes: :mod:`surrogate.files`)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from surrogate.files import atomic_savez, atomic_write_json, remove_orphans

from .state import LearnerState

__all__ = ["RoundStore"]


class RoundStore:
    """Checkpoints of an active-learning run in ``workdir``.

    Layout: ``data-NNNN.npz`` (all labelled points after round NNNN), ``model-NNNN.pt`` (its
    model) and ``state.json`` (round, history, settings, and which two files belong to it).
    :meth:`save_state` and :meth:`load_state` write and read a whole
    :class:`~sampling.state.LearnerState`; :meth:`save` and :meth:`load` are the file layer
    beneath them.
    A round writes its data and model first and ``state.json`` last, each atomically; only then
    are older rounds' files removed.  ``state.json`` therefore always names complete files, and a
    kill at any point leaves the last finished round intact.
    """

    def __init__(self, workdir) -> None:
        self.dir = Path(workdir)
        self.dir.mkdir(parents=True, exist_ok=True)
        remove_orphans(self.dir)  # temporary files of a killed run

    @property
    def state_path(self) -> Path:
        return self.dir / "state.json"

    def exists(self) -> bool:
        return self.state_path.exists()

    def seconds_done(self) -> float:
        """Solver and training seconds of the rounds checkpointed here (0 when none or unreadable)."""
        try:
            rounds = json.loads(self.state_path.read_text())["history"]["rounds"]
            return float(sum(r.get("label_seconds", 0.0) + r.get("train_seconds", 0.0) for r in rounds))
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return 0.0

    def save(self, state: dict, data: dict[str, np.ndarray], model) -> None:
        """Write one finished round: data, model, then the state that names both."""
        r = int(state["round"])
        data_name, model_name = f"data-{r:04d}.npz", f"model-{r:04d}.pt"
        atomic_savez(self.dir / data_name, **data)
        model.save(self.dir / model_name)
        atomic_write_json(self.state_path, {**state, "data": data_name, "model": model_name})
        for old in [*self.dir.glob("data-*.npz"), *self.dir.glob("model-*.pt")]:
            if old.name not in (data_name, model_name):
                old.unlink(missing_ok=True)

    def load(self):
        """Return ``(state, data, model_path)`` of the last finished round."""
        try:
            state = json.loads(self.state_path.read_text())
            data_path = self.dir / state["data"]
            model_path = self.dir / state["model"]
        except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ValueError(f"checkpoint {self.state_path} is unreadable: {exc!r}") from None
        try:
            with open(data_path, "rb") as fh, np.load(fh) as f:
                data = {k: f[k] for k in f.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ValueError(f"checkpoint data {data_path} is unreadable: {exc}") from None
        if not model_path.exists():
            raise ValueError(f"checkpoint {self.state_path} names {model_path.name}, which is missing")
        return state, data, model_path

    def save_state(self, state: LearnerState, settings: dict) -> None:
        """Write ``state`` after a finished round, with the run's ``settings`` (JSON-able)."""
        meta, arrays = state.to_files()
        self.save({**meta, **settings}, arrays, state.model)

    def load_state(self, load_model, scale, check=None) -> LearnerState:
        """The :class:`LearnerState` of the last finished round.

        ``check(meta)``, when given, sees the whole ``state.json`` (the run's settings among it)
        first and raises to refuse it; ``load_model(path)`` then reads the round's model;
        ``scale`` is the domain box's width (see :meth:`LearnerState.from_files`).
        """
        meta, data, model_path = self.load()
        if check is not None:
            check(meta)
        model = load_model(model_path)
        try:
            return LearnerState.from_files(meta, data, model, scale)
        except KeyError as exc:
            raise ValueError(
                f"checkpoint {self.state_path} is incomplete: {meta.get('data')} or state.json has no {exc.args[0]!r}"
            ) from None
