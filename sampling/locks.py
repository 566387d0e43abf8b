"""One writer at a time: an exclusive ``flock`` on a lock file, released by the kernel when the process dies.

:class:`ExclusiveLock` takes it without waiting and writes the holder's pid into the file, so a
second writer is refused in one line that names the holder.  The label store
(:class:`sampling.store.LabelStore`) and a training run's output directory
(:func:`sampling.training.train_system`) and a study's (``roa study``) hold one each: the same
file, ``OUT/.lock`` (:func:`output_lock`).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

__all__ = ["ExclusiveLock", "output_lock"]


class ExclusiveLock:
    """An exclusive, non-blocking ``flock`` on ``path`` (created if missing) until :meth:`release`.

    Parameters
    ----------
    path : path
        The lock file.
    busy : callable
        ``busy(holder) -> Exception`` raised when another process holds it (``holder``: ``"pid N"``).
    """

    def __init__(self, path, busy) -> None:
        self.path = Path(path)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise busy(holder) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}".encode(), 0)
        self._fd = fd

    def release(self) -> None:
        """Give the lock back (again: nothing)."""
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "ExclusiveLock":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def output_lock(out, error: type[Exception] = ValueError) -> ExclusiveLock:
    """The lock of a run's output directory, ``OUT/.lock``, shared by ``roa train``, ``roa study`` and ``roa basins --learn``:
    a second run into the same ``out`` would resume or mix the first's checkpoints, passes and tables.

    Parameters
    ----------
    out : path
        The output directory (it exists).
    error : exception class
        What a busy directory raises (the command line's own error class where a command takes it).
    """
    out = Path(out)
    return ExclusiveLock(out / ".lock", lambda holder: error(
        f"--out {out} is in use by another training run or study ({holder}); wait for it to finish or choose "
        "another --out"))
