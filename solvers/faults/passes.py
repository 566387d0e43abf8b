"""A batched scan of a fault's edges, pass by pass, and its checkpoints: each pass's outcomes on disk.

:func:`scan_edges` is the one skeleton of :func:`~solvers.faults.batch.clearing_windows_many`
(over clearing times) and :func:`~solvers.faults.ride_through.ride_through_many` (over the scale
of a voltage profile's times): a sequence of passes (the grid, then each refinement pass of
:func:`~solvers.faults.edges.refine_edges_many`), each pass's points following from the outcomes
of the passes before it.  With a :class:`PassStore` every pass's outcomes are written (atomically: a temporary file,
then a rename) once the pass is done, and a run started again over the same store reads them
back instead of simulating: it takes the same passes and gives the same result, simulating only
what the killed run had not finished.  The store is keyed by everything the outcomes depend on
(the plants, their start points, the scan's settings); a store written for another scan is
refused, not mixed in.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from .clearing import Outcomes
from .edges import refine_edges_many

__all__ = ["PassStore", "scan_edges", "checkpointed", "split_rows"]

_FIELDS = ("t_clear", "stable", "status", "time_to_region", "z_post")


class PassStore:
    """A directory of finished passes (``NAME.npz``), all of one scan.

    Parameters
    ----------
    directory : path
        Created if missing.
    key : str
        What the outcomes depend on (:meth:`key_of`); every pass file records it.
    """

    def __init__(self, directory, key: str) -> None:
        self.directory = Path(directory)
        if self.directory.exists() and not self.directory.is_dir():
            raise ValueError(f"checkpoint {self.directory} is a file, not a directory of passes")
        self.directory.mkdir(parents=True, exist_ok=True)
        self.key = str(key)
        self.loaded = 0
        self.saved = 0

    @staticmethod
    def key_of(scenarios, **settings) -> str:
        """A digest of the scenarios' plants, start points, initial regions and clearing switches and of the
        scan's settings."""
        h = hashlib.sha256()
        for sc in scenarios:
            h.update(sc.fault_on.fingerprint.encode())
            h.update(sc.post_fault.fingerprint.encode())
            h.update(np.asarray(sc.start, dtype=np.float64).tobytes())
            e = sc.ellipsoid  # the initial region the labels enter
            for a in (e.center, e.P, [e.level]):
                h.update(np.asarray(a, dtype=np.float64).tobytes())
            tr = sc.transfer  # the clearing switch (a plant scenario's is the case's: in the fingerprints)
            h.update(f"{getattr(tr, '__module__', '')}.{getattr(tr, '__qualname__', type(tr).__name__)}".encode())
        h.update(json.dumps(settings, sort_keys=True).encode())
        return h.hexdigest()[:24]

    def load(self, name: str, t_clear: np.ndarray) -> dict | None:
        """The outcomes of pass ``name`` if it was finished, else None.

        Raises
        ------
        ValueError
            When the file belongs to another scan, or holds other clearing times than this pass
            asks for.
        """
        p = self.directory / f"{name}.npz"
        if not p.exists():
            return None
        try:
            with np.load(p, allow_pickle=False) as f:
                got = {k: f[k] for k in ("key", *_FIELDS)}
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"checkpoint {p} cannot be read ({exc}): remove it to simulate that pass again") from None
        if str(got["key"]) != self.key:
            raise ValueError(f"checkpoint {self.directory} holds the passes of another scan (other plants or "
                             "settings): remove it or write this one elsewhere")
        if not np.array_equal(got["t_clear"], np.asarray(t_clear, dtype=np.float64)):
            raise ValueError(f"checkpoint {p} holds other clearing times than this pass: remove the directory")
        self.loaded += 1
        return got

    def save(self, name: str, **arrays) -> None:
        """Write pass ``name``'s outcomes (``t_clear``, ``stable``, ``status``, ``time_to_region``, ``z_post``)."""
        fd, tmp = tempfile.mkstemp(dir=self.directory, prefix=f".{name}.", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, key=np.array(self.key), **{k: np.asarray(arrays[k]) for k in _FIELDS})
            os.replace(tmp, self.directory / f"{name}.npz")
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self.saved += 1


def scan_edges(grid: np.ndarray, n_members: int, simulate, tol: float, points_per_pass: int = 9, *,
               store: PassStore | None = None, name: str = "family0000"):
    """One family's scan: every member's outcomes on ``grid``, then each change of stability bracketed to ``tol``.

    Parameters
    ----------
    grid : ndarray
        The first pass's points, the same for every member (clearing times [s], or scales [-]).
    n_members : int
    simulate : callable
        ``simulate(list of point arrays, one per member) -> list of Outcomes``: one batch per pass.
    tol, points_per_pass
        As :func:`~solvers.faults.edges.refine_edges_many`.
    store : PassStore, optional
        Each finished pass is written there as ``{name}-pass{k:03d}``, and read back instead of
        simulated when a run is started again (:func:`checkpointed`).
    name : str
        The family's name in ``store``.

    Returns
    -------
    first : list of Outcomes
        Each member's outcomes on ``grid``.
    refined : list of (ndarray, ndarray, int)
        Each member's sorted points, their stability and the number of refinement points.
    """
    passes = itertools.count()

    def outcomes(points) -> list[Outcomes]:
        return checkpointed(store, f"{name}-pass{next(passes):03d}", points, simulate)

    first = outcomes([grid] * n_members)
    refined, _ = refine_edges_many(lambda points: [o.stable for o in outcomes(points)], [grid] * n_members,
                                   [o.stable for o in first], tol, points_per_pass)
    return first, refined


def checkpointed(store: PassStore | None, name: str, points, simulate) -> list[Outcomes]:
    """A pass's outcomes: read back from ``store`` where it was finished, else simulated (and written)."""
    flat = np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1) for p in points]) if points else np.zeros(0)
    got = None if store is None else store.load(name, flat)
    if got is None:
        out = simulate(points)
        if store is not None:
            store.save(name, t_clear=flat, **{f: np.concatenate([getattr(o, f) for o in out])
                                              for f in ("stable", "status", "time_to_region", "z_post")})
        return out
    return [Outcomes(*part) for part in split_rows(points, got["t_clear"], got["stable"], got["status"],
                                                   got["time_to_region"], got["z_post"])]


def split_rows(parts, *arrays) -> list[tuple]:
    """Rows of ``arrays`` (one batch) back into the ``parts`` they came from: per part, each array's slice."""
    out, lo = [], 0
    for part in parts:
        n = len(np.asarray(part).reshape(-1))
        out.append(tuple(a[lo:lo + n] for a in arrays))
        lo += n
    return out
