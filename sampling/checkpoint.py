"""Atomic files and round checkpoints: a killed run resumes with no labels lost, no corrupt file."""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_write_bytes", "atomic_write_json", "atomic_savez", "RoundStore"]


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory, fsync, rename."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(p.parent)


def atomic_write_json(path, obj) -> None:
    atomic_write_bytes(path, json.dumps(obj, indent=2, sort_keys=True).encode())


def atomic_savez(path, **arrays) -> None:
    """``numpy.savez`` (uncompressed), atomically."""
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


class RoundStore:
    """Checkpoints of an active-learning run in ``workdir``.

    Layout: ``data-NNNN.npz`` (all labelled points after round NNNN), ``model-NNNN.pt`` (its
    model) and ``state.json`` (round, history, settings, and which two files belong to it).
    A round writes its data and model first and ``state.json`` last, each atomically; only then
    are older rounds' files removed.  ``state.json`` therefore always names complete files, and a
    kill at any point leaves the last finished round intact.
    """

    def __init__(self, workdir) -> None:
        self.dir = Path(workdir)
        self.dir.mkdir(parents=True, exist_ok=True)

    @property
    def state_path(self) -> Path:
        return self.dir / "state.json"

    def exists(self) -> bool:
        return self.state_path.exists()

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
