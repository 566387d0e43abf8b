"""The labelled data on disk: an appendable zarr store, one group per run, that survives a kill.

Layout (zarr format 3, readable with plain ``zarr.open_group(path, mode="r")``)::

    STORE/                      the root group; attrs: {"format": "wpp-roa labels", "version": 1}
      RUN/                      one group per run; attrs: fingerprint, dim, names, rows, ...
        z              (n, dim) float64   coordinates [analysis units, docs/model.md]
        label          (n,)     bool      True = stable
        kind           (n,)     int8      label kind (KINDS: 0 tlroa, 1 roa)
        horizon        (n,)     float64   horizon of the label [s]
        time_to_region (n,)     float64   [s], inf where not known or not entered
        status         (n,)     int8      solver status (solvers.Status; -1: none, a reverse run's sample)
        outcome        (n,)     int8      why the run stopped (solvers.ode.status.Outcome: settled, pole slip,
                                          ...; -1: no run of its own, or stored before outcomes were recorded)
        round          (n,)     int32     active-learning round (-1: outside the loop)
        source         (n,)     int8      SOURCES: uniform, acquired, reverse, validation, test, baseline, along

An append writes the rows of every array first and the group's ``rows`` attribute last; every
zarr file write is atomic (write then rename, zarr >= 3.1.3), every chunk carries a CRC32C, so ``rows`` always counts complete rows.  A kill
between the two leaves rows past ``rows``, which the next writer cuts off and a reader ignores:
read ``arr[: group.attrs["rows"]]`` with plain zarr.  One writer at a time: :class:`LabelStore`
holds an exclusive ``flock`` on ``STORE.lock`` beside it (released by the kernel when the process dies,
even by SIGKILL); a second writer gets a one-line refusal.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.region.labels import KINDS

from .locks import ExclusiveLock

__all__ = ["LabelStore", "StoreError", "StoredLabels", "STORE_SOURCES", "KIND_CODES", "answers"]

#: Codes of the ``source`` array.
STORE_SOURCES = {"uniform": 0, "reverse": 1, "acquired": 2, "validation": 3, "test": 4, "baseline": 5, "along": 6}
#: Codes of the ``kind`` array.
KIND_CODES = {kind: code for code, kind in enumerate(KINDS)}  # the solvers' kinds, in their order: 0 tlroa, 1 roa
_FIELDS = {"label": "bool", "kind": "int8", "horizon": "float64", "time_to_region": "float64",
           "status": "int8", "round": "int32", "source": "int8", "outcome": "int8"}
#: Fields a run made before them lacks, with the value its rows read as (a writer adds the array).
_LATER = {"outcome": -1}
_CHUNK = 8192
FORMAT = "wpp-roa labels"


def answers(kind_codes, horizons, labels, kind: str, horizon: float) -> np.ndarray:
    """Which rows answer "does the flow enter A_ini within ``horizon`` [s]?" for label ``kind``.

    Entering within h implies entering within any longer horizon, and not entering within h
    implies not entering within any shorter one: a stable row answers where its horizon is at
    most ``horizon``, an unstable one where it is at least that (same kind in both cases).
    """
    h = np.asarray(horizons, dtype=np.float64)
    eps = 1e-12 * max(1.0, abs(horizon))
    return (np.asarray(kind_codes) == KIND_CODES[kind]) & np.where(labels, h <= horizon + eps, h >= horizon - eps)


class StoreError(ValueError):
    """A store that cannot be used: locked, foreign, damaged (one-line message)."""


@dataclass(frozen=True)
class StoredLabels:
    """Rows of a run's group, as numpy arrays (see the module docstring for the fields)."""

    z: np.ndarray
    label: np.ndarray
    kind: np.ndarray
    horizon: np.ndarray
    time_to_region: np.ndarray
    status: np.ndarray
    round: np.ndarray
    source: np.ndarray
    outcome: np.ndarray

    def select(self, *sources: str) -> "StoredLabels":
        """The rows made by any of ``sources`` (keys of :data:`STORE_SOURCES`)."""
        codes = [STORE_SOURCES[s] for s in sources]
        keep = np.isin(self.source, codes)
        return StoredLabels(**{k: getattr(self, k)[keep] for k in self.__dataclass_fields__})

    def __len__(self) -> int:
        return len(self.label)


def _codecs() -> dict:
    """The codecs of every array: Zstandard, and a CRC32C per chunk, so that a flipped byte is a read
    error, not a silently different label."""
    zarr = _zarr()
    return dict(compressors=[zarr.codecs.ZstdCodec(level=3), zarr.codecs.Crc32cCodec()])


def _zarr():
    try:
        import zarr
    except ImportError:  # pragma: no cover - zarr is a dependency
        raise StoreError("the labelled-data store needs zarr (pip install 'zarr>=3')") from None
    return zarr


class LabelStore:
    """One run's group of a labelled-data store, open for appending (or reading).

    Parameters
    ----------
    path : path
        The store directory (created if missing).
    run : str
        The run's group name.
    fingerprint : str, optional
        The system's fingerprint; a group made for another system is refused.  Required to
        create a group.
    dim : int, optional
        Coordinates per point (required to create a group).
    attrs : dict, optional
        JSON-able attributes recorded when the group is created (case, seed, names).
    mode : {"a", "r"}
        ``"a"``: append (takes the lock, cuts rows past the last complete append); ``"r"``: read.
    """

    def __init__(self, path, run: str, *, fingerprint: str | None = None, dim: int | None = None,
                 attrs: dict | None = None, mode: str = "a") -> None:
        if mode not in ("a", "r"):
            raise ValueError(f"mode must be 'a' or 'r', got {mode!r}")
        if not isinstance(run, str) or not run or "/" in run or run.startswith("."):
            raise StoreError(f"run name must be a plain non-empty name, got {run!r}")
        zarr = _zarr()
        self.path, self.run, self.mode = Path(path), run, mode
        self._writer_lock = None
        if mode == "a":
            if self.path.is_dir() and not (self.path / "zarr.json").exists() and any(self.path.iterdir()):
                raise StoreError(f"store {str(path)!r} is a directory with other files in it, not a labelled-data "
                                 "store (no zarr.json): name a new or an existing store, e.g. OUT/labels.zarr")
            if self.path.exists() and not self.path.is_dir():
                raise StoreError(f"store {str(path)!r} is a file, not a labelled-data store directory")
            self.path.mkdir(parents=True, exist_ok=True)
            self._lock()
        elif not (self.path / "zarr.json").exists():
            raise StoreError(f"{self.path} is not a labelled-data store (no zarr.json)")
        try:
            root = zarr.open_group(str(self.path), mode="a" if mode == "a" else "r", zarr_format=3)
            if mode == "a" and "format" not in root.attrs:
                root.attrs.update({"format": FORMAT, "version": 1})
            if root.attrs.get("format") != FORMAT:
                raise StoreError(f"{self.path} is a zarr store but not a wpp-roa labels store")
            if run in root and mode == "a" and "rows" not in root[run].attrs:
                # a group whose creation never finished (killed, disk full): nothing was committed to it
                del root[run]
            if run in root:
                self.group = root[run]
            elif mode == "r":
                have = sorted(root.group_keys())
                raise StoreError(f"{self.path} has no run {run!r} (runs: {', '.join(have) or 'none'})")
            else:
                self.group = self._create(root, fingerprint, dim, attrs)
            self._check(fingerprint, dim)
            if mode == "a":
                self._add_later_fields()
                self._cut()
            self._index = None
        except StoreError:
            self.close()
            raise
        except Exception as exc:  # zarr/numcodecs errors on damaged metadata or chunks
            self.close()
            raise StoreError(f"store {self.path} (run {run!r}) is unreadable: {type(exc).__name__}: {exc}"
                             .splitlines()[0]) from None

    # ------------------------------------------------------------------ set-up
    @property
    def lock_path(self) -> Path:
        """The writers' lock file, beside the store (inside it zarr would take it for a node)."""
        p = self.path.resolve()
        return p.with_name(p.name + ".lock")

    def _lock(self) -> None:
        self._writer_lock = ExclusiveLock(self.lock_path, lambda holder: StoreError(
            f"store {self.path} is being written by another run ({holder}); wait for it to finish or use another "
            "--store"))

    def _create(self, root, fingerprint, dim, attrs):
        if fingerprint is None or dim is None:
            raise StoreError(f"store {self.path} has no run {self.run!r}; creating one needs its fingerprint and dim")
        g = root.create_group(self.run)
        dim = int(dim)
        # append writes every chunk, even one that equals the fill value: a missing chunk is damage, never data
        codecs = _codecs()
        g.create_array("z", shape=(0, dim), chunks=(_CHUNK, dim), dtype="float64", fill_value=np.nan, **codecs)
        for name, dt in _FIELDS.items():
            g.create_array(name, shape=(0,), chunks=(_CHUNK,), dtype=dt, fill_value=0, **codecs)
        g.attrs.update({**(attrs or {}), "fingerprint": fingerprint, "dim": dim, "all_chunks_written": True, "rows": 0})
        return g

    def _add_later_fields(self) -> None:
        """Give a run made before a field (:data:`_LATER`) its array, every row at the field's old value."""
        missing = [name for name in _LATER if name not in self.group]
        if not missing:
            return
        n = self.rows
        with _zarr().config.set({"array.write_empty_chunks": True}):
            for name in missing:
                arr = self.group.create_array(name, shape=(n,), chunks=(_CHUNK,), dtype=_FIELDS[name], fill_value=0,
                                              **_codecs())
                if n:
                    arr[:] = np.full(n, _LATER[name], _FIELDS[name])

    def _present(self) -> tuple[str, ...]:
        """The row arrays this run has (a run read before a later field was added lacks it)."""
        return tuple(name for name in ("z", *_FIELDS) if name not in _LATER or name in self.group)

    def _check_chunks(self, n: int) -> None:
        """Every chunk that holds one of the ``n`` rows is on disk; a one-line error naming the first missing one.

        zarr reads a missing chunk as its fill value, so a lost file would read as labels (False,
        "uniform").  Runs made before every chunk was written are checked where a fill value
        cannot be data (z NaN, horizon 0, time_to_region 0).
        """
        names = self._present() if self.group.attrs.get("all_chunks_written") else ("z", "horizon", "time_to_region")
        base = self.path / self.run
        for name in names:
            for c in range(-(-n // _CHUNK)):
                key = base / name / "c" / str(c)
                if name == "z":  # (rows, dim) in chunks of (_CHUNK, dim): one chunk column
                    key = key / "0"
                if not key.is_file():
                    lo, hi = c * _CHUNK, min(n, (c + 1) * _CHUNK) - 1
                    raise StoreError(f"store {self.path} run {self.run!r}: chunk {c} of {name!r} (rows {lo}-{hi}) is "
                                     "missing, so those rows cannot be read; restore the store from a copy or remove "
                                     "the run")

    def _check(self, fingerprint, dim) -> None:
        a = self.group.attrs
        rows = a.get("rows")
        if rows is None:
            raise StoreError(f"store {self.path} run {self.run!r} was never finished being created (it has no rows "
                             f"attribute), so it holds nothing: the next roa train on it makes it again, or delete "
                             f"{self.path / self.run}")
        if not isinstance(rows, int) or rows < 0:
            raise StoreError(f"store {self.path} run {self.run!r}: attribute rows is {rows!r}, not a count")
        if fingerprint is not None and a.get("fingerprint") != fingerprint:
            raise StoreError(f"store {self.path} run {self.run!r} holds labels of system {a.get('fingerprint')!r}, "
                             f"not of this one ({fingerprint!r})")
        if dim is not None and a.get("dim") != int(dim):
            raise StoreError(f"store {self.path} run {self.run!r} has dim {a.get('dim')!r}, this system {dim}")
        for name in self._present():  # a run made before a later field reads it as its old value
            if name not in self.group:
                raise StoreError(f"store {self.path} run {self.run!r} lacks the array {name!r}")
            if self.group[name].shape[0] < rows:
                raise StoreError(f"store {self.path} run {self.run!r}: array {name!r} has "
                                 f"{self.group[name].shape[0]} rows, fewer than the {rows} recorded")
        if self.group["z"].ndim != 2 or self.group["z"].shape[1] != a.get("dim"):
            raise StoreError(f"store {self.path} run {self.run!r}: z has shape {self.group['z'].shape}")

    def _cut(self) -> None:
        """Drop rows past ``rows`` (an append killed before its commit)."""
        n = self.rows
        for name in self._present():
            arr = self.group[name]
            if arr.shape[0] != n:
                arr.resize((n, *arr.shape[1:]))

    @staticmethod
    def runs(path) -> list[str]:
        """The run names of the store at ``path`` (one-line :class:`StoreError` if it is none)."""
        zarr = _zarr()
        if not (Path(path) / "zarr.json").exists():
            raise StoreError(f"{path} is not a labelled-data store (no zarr.json)")
        try:
            root = zarr.open_group(str(path), mode="r", zarr_format=3)
            if root.attrs.get("format") != FORMAT:
                raise StoreError(f"{path} is a zarr store but not a wpp-roa labels store")
            return sorted(root.group_keys())
        except StoreError:
            raise
        except Exception as exc:
            raise StoreError(f"store {path} is unreadable: {type(exc).__name__}: {exc}".splitlines()[0]) from None

    # ------------------------------------------------------------------ use
    @property
    def rows(self) -> int:
        """Complete rows in the run."""
        return int(self.group.attrs["rows"])

    @property
    def attrs(self) -> dict:
        return dict(self.group.attrs)

    def require_settings(self, **settings) -> None:
        """Label settings this run's rows must share (``modulo_period=True``, ...): recorded while
        the run is empty, compared once it has rows (a setting never recorded counts as its default,
        False); a one-line :class:`StoreError` where they differ, since rows of another question
        would otherwise be reused."""
        recorded = dict(self.group.attrs.get("label_settings") or {})
        if self.rows:
            for key, want in settings.items():
                have = recorded.get(key, False)
                if have != want:
                    raise StoreError(f"store {self.path} run {self.run!r} holds labels made with {key} = {have!r}, "
                                     f"this run asks for {want!r}: use another --run or --store")
        elif self.mode == "a":
            self.group.attrs["label_settings"] = {**recorded, **settings}

    def read(self) -> StoredLabels:
        """All complete rows."""
        n = self.rows
        self._check_chunks(n)
        try:
            return StoredLabels(z=self.group["z"][:n], **{k: self.group[k][:n] if k in self.group
                                                          else np.full(n, _LATER[k], _FIELDS[k]) for k in _FIELDS})
        except Exception as exc:  # a truncated or corrupt chunk
            raise StoreError(f"store {self.path} run {self.run!r} has a damaged chunk: {type(exc).__name__}: {exc}"
                             .splitlines()[0]) from None

    def append(self, z, label, *, kind: str, horizon: float, source: str, round: int = -1,
               time_to_region=None, status=None, outcome=None) -> int:
        """Append labelled points as one atomic step; returns the new row count.

        Parameters
        ----------
        z : array_like, shape (k, dim)
            Coordinates [analysis units].
        label : array_like of bool, shape (k,)
        kind : {"tlroa", "roa"}
        horizon : float
            Horizon of the labels [s].
        source : str
            A key of :data:`STORE_SOURCES`.
        round : int
            Active-learning round (-1: none).
        time_to_region : array_like, shape (k,), optional
            [s] (default inf).
        status : array_like of int, shape (k,), optional
            Solver statuses (default -1).
        outcome : array_like of int, shape (k,), optional
            Why each run stopped (:class:`solvers.ode.status.Outcome` codes; default -1, unknown).
        """
        if self.mode != "a":
            raise StoreError(f"store {self.path} is open for reading")
        z = np.asarray(z, dtype=np.float64)
        k = len(z)
        if z.ndim != 2 or z.shape[1] != self.group.attrs["dim"]:
            raise StoreError(f"append: z must have shape (k, {self.group.attrs['dim']}), got {z.shape}")
        if kind not in KIND_CODES or source not in STORE_SOURCES:
            raise StoreError(f"append: unknown kind {kind!r} or source {source!r}")
        cols = {
            "label": np.asarray(label, dtype=bool).reshape(-1),
            "kind": np.full(k, KIND_CODES[kind], np.int8),
            "horizon": np.full(k, float(horizon)),
            "time_to_region": np.full(k, np.inf) if time_to_region is None else np.asarray(time_to_region, np.float64),
            "status": np.full(k, -1, np.int8) if status is None else np.asarray(status, np.int8),
            "round": np.full(k, int(round), np.int32),
            "source": np.full(k, STORE_SOURCES[source], np.int8),
            "outcome": np.full(k, -1, np.int8) if outcome is None else np.asarray(outcome, np.int8),
        }
        for name, v in cols.items():
            if v.shape != (k,):
                raise StoreError(f"append: {name} must have shape ({k},), got {v.shape}")
        if k == 0:
            return self.rows
        n = self.rows
        with _zarr().config.set({"array.write_empty_chunks": True}):  # a missing chunk is then never data
            for name, v in (("z", z), *cols.items()):
                arr = self.group[name]
                arr.resize((n + k, *arr.shape[1:]))
                arr[n:n + k] = v
        self.group.attrs["rows"] = n + k  # the commit: written last, atomically
        if self._index is not None:
            self._add_to_index(z, n, cols["kind"], cols["horizon"], cols["label"])
        return n + k

    # ------------------------------------------------------------------ lookup
    def _add_to_index(self, z: np.ndarray, first: int, kind, horizon, label) -> None:
        for i, row in enumerate(np.ascontiguousarray(z, dtype=np.float64)):
            self._index.setdefault(row.tobytes(), []).append(first + i)
        self._answers = [np.concatenate([a, np.asarray(b)]) for a, b in zip(self._answers, (kind, horizon, label))]

    def lookup(self, z, *, kind: str | None = None, horizon: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(found, row)``: which points of ``z`` the run already holds and their row (-1 where not found).

        A row matches a point with the same coordinates, bit for bit.  With ``kind`` and
        ``horizon`` [s] it must also answer that question: the same label kind, and a stable row
        labelled at a horizon of at most ``horizon`` or an unstable one at least ``horizon``
        (entering A_ini within h implies entering within any longer horizon); a row of another
        question is not reused.
        """
        if self._index is None:
            self._index, self._answers = {}, [np.zeros(0, np.int8), np.zeros(0), np.zeros(0, bool)]
            if self.rows:
                old = self.read()
                self._add_to_index(old.z, 0, old.kind, old.horizon, old.label)
        z = np.ascontiguousarray(np.asarray(z, dtype=np.float64))
        if (kind is None) != (horizon is None):
            raise ValueError("lookup: give both kind and horizon, or neither")
        if kind is not None and kind not in KIND_CODES:
            raise StoreError(f"lookup: unknown kind {kind!r}")
        ok = None if kind is None else answers(*self._answers, kind, horizon)

        def pick(cands):
            return next((r for r in cands if ok is None or ok[r]), -1)

        rows = np.array([pick(self._index[key]) if key in self._index else -1 for key in (r.tobytes() for r in z)],
                        dtype=np.int64)
        return rows >= 0, rows

    def close(self) -> None:
        """Release the writer's lock."""
        if self._writer_lock is not None:
            self._writer_lock.release()
            self._writer_lock = None

    def __enter__(self) -> "LabelStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
