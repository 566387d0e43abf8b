"""Batches of independent solver runs handed to an executor: results as they finish, retries.

The executor protocol is one method: ``executor.submit(fn, *args)`` returning a future with
``.result()`` and ``.add_done_callback(cb)``.  A :class:`concurrent.futures.Executor` and a Dask
``distributed.Client`` both satisfy it; building one (a process pool, a ``LocalCluster``, a
client of a running scheduler) is :mod:`sampling.executors`' job, so this module imports
neither Dask nor anything of the project's other packages.

A task carries its batch's points and the pickled work description (system, settings), a few
kilobytes; each worker process unpickles a description once (cached by its digest) and sets its
torch threads (one unless told otherwise: torch's default OpenMP threads of several processes
spin against each other on a shared machine).
"""

from __future__ import annotations

import hashlib
import pickle
import queue
from typing import Callable

import numpy as np

from .checks import positive_int

__all__ = ["run_batches", "batch_bounds", "check_executor", "DEFAULT_RETRIES"]

#: Resubmissions of a failed task before its error is raised.
DEFAULT_RETRIES = 2

_CACHE: dict[str, object] = {}


def _dumps(obj) -> bytes:
    try:  # cloudpickle (shipped with Dask) also takes lambdas and locally defined systems
        import cloudpickle

        return cloudpickle.dumps(obj)
    except ImportError:
        return pickle.dumps(obj)


def _task(blob: bytes, digest: str, z: np.ndarray, threads: int | None):
    """Run one batch in a worker: ``fn(z)`` with the work ``fn`` that ``blob`` pickles."""
    if threads is not None:
        import torch

        if torch.get_num_threads() != threads:
            torch.set_num_threads(threads)
    fn = _CACHE.get(digest)
    if fn is None:
        fn = _CACHE[digest] = pickle.loads(blob)
        while len(_CACHE) > 8:  # a long-lived worker sees a few systems, not thousands
            _CACHE.pop(next(iter(_CACHE)))
    return fn(z)


def check_executor(executor) -> None:
    """A ``TypeError`` naming the problem unless ``executor`` is None or has ``submit(fn, *args)``."""
    if executor is not None and not callable(getattr(executor, "submit", None)):
        hint = (f": build one with sampling.executors.open_executor({executor!r})" if isinstance(executor, str)
                else "")
        raise TypeError("executor must have submit(fn, *args) returning a future (a concurrent.futures.Executor, "
                        f"a distributed.Client), got {type(executor).__name__} {executor!r}{hint}")


def batch_bounds(n: int, batch_size: int) -> list[tuple[int, int]]:
    """``[(lo, hi), ...]`` covering ``range(n)`` in batches of at most ``batch_size``."""
    batch_size = positive_int("batch_size", batch_size)
    return [(lo, min(lo + batch_size, n)) for lo in range(0, n, batch_size)]


def run_batches(
    fn: Callable[[np.ndarray], object],
    z: np.ndarray,
    executor,
    *,
    batch_size: int,
    on_result: Callable[[int, int, object], None],
    retries: int = DEFAULT_RETRIES,
    threads: int | None = 1,
) -> None:
    """Apply ``fn`` to row batches of ``z`` on ``executor``, calling ``on_result`` as each finishes.

    Parameters
    ----------
    fn : callable
        ``fn(z_batch) -> result``; picklable (by cloudpickle where installed).  It must not
        depend on which batch it sees: batches are independent.
    z : ndarray, shape (n, dim)
        All points.
    executor : object
        Anything with ``submit(fn, *args)`` returning a future (``.result()``,
        ``.add_done_callback``); ``None`` runs the batches here, in order.
    batch_size : int
        Points per task.
    on_result : callable
        ``on_result(lo, hi, result)`` for rows ``lo:hi``, called in this thread, once per batch,
        in the order the batches finish.
    retries : int
        A task whose future raises (a worker lost, an error) is submitted again this many times;
        then the last error is raised.  A batch is reported once, so nothing is lost or doubled.
    threads : int or None
        torch threads of each worker (``None``: leave them as they are).
    """
    bounds = batch_bounds(len(z), batch_size)
    check_executor(executor)
    if executor is None:
        for lo, hi in bounds:
            on_result(lo, hi, fn(z[lo:hi]))
        return
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    blob = _dumps(fn)
    digest = hashlib.sha1(blob).hexdigest()
    done: queue.Queue = queue.Queue()
    hi_of = dict(bounds)
    tries = {lo: 0 for lo, _ in bounds}
    futures = {}

    def submit(lo: int) -> None:
        fut = executor.submit(_task, blob, digest, np.ascontiguousarray(z[lo:hi_of[lo]]), threads)
        futures[lo] = fut
        fut.add_done_callback(lambda f, lo=lo: done.put((lo, f)))

    for lo, _ in bounds:
        submit(lo)
    left = len(bounds)
    try:
        while left:
            lo, fut = done.get()
            if futures.get(lo) is not fut:  # a superseded try
                continue
            try:
                result = fut.result()
            except Exception as exc:  # noqa: BLE001 - any task failure is retried, then raised
                tries[lo] += 1
                if tries[lo] > retries:
                    raise RuntimeError(
                        f"a labelling task (rows {lo}:{hi_of[lo]}) failed {tries[lo]} times: {exc!r}"
                    ) from exc
                submit(lo)
                continue
            del futures[lo]
            left -= 1
            on_result(lo, hi_of[lo], result)
    finally:
        for fut in futures.values():  # on error or interrupt: drop what is still queued
            fut.cancel()
