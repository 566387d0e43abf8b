"""Where labelling runs: in-process, a process pool, or Dask (a LocalCluster or a running scheduler).

:func:`parse_executor` reads the ``--executor`` text (``local``, ``processes[=N]``,
``dask[=N|ADDRESS]``); :func:`open_executor` builds the executor and shuts it down after use.
``solvers.label_details(..., executor=ex)`` takes what it yields (``None`` for ``local``).
Dask is imported only when asked for.  Every worker process runs one torch thread unless told
otherwise: the tasks set it (``solvers.ode.parallel``), the process pool's initializer and Dask's
nanny (``OMP_NUM_THREADS=1`` before a worker starts) set it too.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from dataclasses import dataclass
from typing import Iterator

__all__ = ["ExecutorSpec", "parse_executor", "open_executor", "RestartingProcessPool", "EXECUTOR_HELP"]

EXECUTOR_HELP = ("where labelling runs: local (this process, default), processes[=N] (a pool of N "
                 "processes), dask[=N] (a local Dask cluster of N workers) or dask=ADDRESS (a running "
                 "Dask scheduler, e.g. tcp://host:8786)")


@dataclass(frozen=True)
class ExecutorSpec:
    """A parsed ``--executor``: ``kind`` in {"local", "processes", "dask"}, ``workers`` (a count
    or ``None`` for one per core) and ``address`` (a Dask scheduler's, or ``None``)."""

    kind: str
    workers: int | None = None
    address: str | None = None

    def __str__(self) -> str:
        if self.kind == "local":
            return "local"
        arg = self.address if self.address else (str(self.workers) if self.workers else "")
        return f"{self.kind}={arg}" if arg else self.kind


def parse_executor(text: str) -> ExecutorSpec:
    """Read ``local``, ``processes[=N]``, ``dask[=N]`` or ``dask=ADDRESS``; one-line ``ValueError`` else."""
    if not isinstance(text, str):
        raise ValueError(f"--executor must be a string, got {text!r}")
    kind, eq, arg = text.strip().partition("=")
    kind = kind.strip().lower()
    if kind not in ("local", "processes", "dask"):
        raise ValueError(f"--executor must be local, processes[=N] or dask[=N|ADDRESS], got {text!r}")
    if kind == "local":
        if eq:
            raise ValueError(f"--executor local takes no argument, got {text!r}")
        return ExecutorSpec("local")
    arg = arg.strip()
    if eq and not arg:
        raise ValueError(f"--executor {kind}= needs a value, got {text!r}")
    if not arg:
        return ExecutorSpec(kind)
    if arg.lstrip("+-").isdigit():
        n = int(arg)
        if not 1 <= n <= 4096:
            raise ValueError(f"--executor {kind}=N needs a worker count 1 <= N <= 4096, got {arg}")
        return ExecutorSpec(kind, workers=n)
    if kind == "processes":
        raise ValueError(f"--executor processes=N needs a worker count, got {arg!r}")
    return ExecutorSpec(kind, address=_check_address(arg))


def _check_address(arg: str) -> str:
    """A Dask scheduler address the command can reach: ``[tcp://]host:port``; one-line errors else."""
    scheme, sep, rest = arg.partition("://")
    if not sep:
        scheme, rest = "tcp", arg
    scheme = scheme.lower()
    if scheme == "inproc":
        raise ValueError(f"--executor dask={arg}: an inproc:// scheduler lives inside one Python process; "
                         "from the command line give tcp://host:port")
    if scheme in ("tls", "wss"):
        raise ValueError(f"--executor dask={arg}: a {scheme}:// scheduler needs TLS certificates, which --executor "
                         "does not take; connect a distributed.Client with them and pass it from Python")
    if scheme not in ("tcp", "ws", "ucx"):
        raise ValueError(f"--executor dask={arg}: unknown scheme {scheme!r}; give tcp://host:port")
    host, colon, port = rest.rpartition(":")
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"--executor dask={arg} needs a scheduler address host:port (port 1-65535), such as "
                         "tcp://host:8786")
    return arg


class RestartingProcessPool:
    """A spawn-context process pool that replaces itself when a worker dies.

    A :class:`concurrent.futures.ProcessPoolExecutor` whose worker is killed (SIGKILL, the OOM
    killer) is broken for good: every pending future raises ``BrokenProcessPool`` and so does
    every later ``submit``.  Here ``submit`` on a broken pool starts a fresh one, so the
    failed tasks that :func:`solvers.ode.parallel.run_batches` resubmits run again, as on Dask.
    """

    def __init__(self, workers: int, threads: int) -> None:
        self.workers, self.threads = int(workers), int(threads)
        self.restarts = 0
        self._pool = self._new()

    def _new(self):
        from concurrent.futures import ProcessPoolExecutor

        # spawn: a forked child would inherit the parent's torch thread pool mid-state
        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_one_thread, initargs=(self.threads,))

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures.process import BrokenProcessPool

        try:
            return self._pool.submit(fn, *args, **kwargs)
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new()
            self.restarts += 1
            return self._pool.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)

    def __enter__(self) -> "RestartingProcessPool":
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()


def _one_thread(threads: int) -> None:
    """Initializer of a pool's worker processes."""
    import torch

    torch.set_num_threads(threads)


@contextlib.contextmanager
def open_executor(spec: str | ExecutorSpec | None, *, threads: int = 1) -> Iterator[object]:
    """The executor ``spec`` names, shut down when the ``with`` block ends.

    Parameters
    ----------
    spec : str or ExecutorSpec or None
        ``None`` or ``"local"``: yields ``None`` (label in this process).
    threads : int
        torch threads per worker process.

    Yields
    ------
    None, RestartingProcessPool or distributed.Client
    """
    if spec is None:
        yield None
        return
    if isinstance(spec, str):
        spec = parse_executor(spec)
    n = spec.workers or os.cpu_count() or 1
    if spec.kind == "local":
        yield None
    elif spec.kind == "processes":
        with RestartingProcessPool(n, threads) as pool:
            yield pool
    else:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ValueError("--executor dask needs dask.distributed (pip install 'dask[distributed]')") from None
        if spec.address:
            try:
                client = Client(spec.address, timeout="10s")
            except (OSError, TimeoutError, TypeError, ValueError) as exc:
                raise ValueError(f"no Dask scheduler answers at {spec.address}: {exc}".splitlines()[0]) from None
            with client:
                yield client
        else:
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                              env={"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}) as cluster:
                with Client(cluster) as client:
                    yield client
