"""Atomic file writes: a reader sees the old file or the new one, never a torn one.

Used by :meth:`surrogate.StabilitySurrogate.save` and by the round store of the learning loop
(:mod:`sampling.checkpoint`).  Each write goes to a temporary file in the destination's
directory, is flushed and fsynced, given the mode a plain ``open`` would give (0666 less the
umask), renamed over the destination with ``os.replace`` and the directory fsynced, so the
rename itself is durable.  A write that fails (a full disk) raises ``OSError`` naming the file and
leaves no temporary file; :func:`remove_orphans` removes those a killed process left behind.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_json", "atomic_savez", "remove_orphans", "file_mode"]


def file_mode() -> int:
    """0666 less the process umask: the mode ``open(path, "w")`` gives a new file."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)  # no /proc: read the umask by setting it (and back at once)
    os.umask(mask)
    return 0o666 & ~mask


def remove_orphans(directory) -> list[Path]:
    """Remove the temporary files (``.NAME.*.tmp``) that a killed :func:`atomic_write` left in ``directory``.

    Call it where no other process writes into ``directory`` (at the start of a run).

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    d = Path(directory)
    gone = []
    if d.is_dir():
        for p in d.glob(".*.tmp"):
            if p.is_file():
                p.unlink(missing_ok=True)
                gone.append(p)
    return gone


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path, write: Callable, *, make_parents: bool = True) -> Path:
    """Call ``write(fh)`` on a binary file that replaces ``path`` atomically once it returns.

    Parameters
    ----------
    path : str or path-like
        Destination.
    make_parents : bool
        Create missing parent directories (else a missing directory raises ``FileNotFoundError``).
    write : callable
        ``write(fh)`` writes the content to the open binary file ``fh``.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    p = Path(path)
    directory = p.parent if str(p.parent) else Path(".")
    if make_parents:
        directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OSError(exc.errno, f"cannot write {p}: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(directory)
    return p


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data))


def atomic_write_json(path, obj) -> Path:
    """Write ``obj`` as indented, key-sorted JSON to ``path`` atomically."""
    return atomic_write_bytes(path, json.dumps(obj, indent=2, sort_keys=True).encode())


def atomic_savez(path, **arrays) -> Path:
    """``numpy.savez`` (uncompressed) to ``path``, atomically."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())
