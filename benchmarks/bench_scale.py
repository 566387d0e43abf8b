"""Labelling at scale: in-process vs a 2-worker Dask LocalCluster vs a process pool, side by side.

    python benchmarks/bench_scale.py [--points 100000] [--workers 2] [--batch 5000] [--tiny-tasks 400]
                                     [--skip-busy]

On ``--points`` uniform points of the seed case's domain (``tlroa``, T = 2.25 s, default
tolerances) it measures, in one run:

* labels/s in-process (one torch thread), on a ``--workers`` LocalCluster (one thread per worker)
  and on a process pool of as many processes; the executors' start-up is timed apart, and every
  label is checked equal to the in-process ones;
* the overhead per task: ``--tiny-tasks`` empty tasks on the cluster (tasks/s the scheduler
  and workers sustain, with the round trip of each) and the bytes a task carries (the pickled
  work description plus its points), which say how far more workers would scale: a cluster
  keeps its workers busy while tasks last much longer than the per-task overhead;
* labels/s while another busy process (a torch matrix-product loop on every core) shares the
  machine, in-process and on the cluster, with one torch thread per process and with as many
  threads as cores (torch's default), the rule's effect.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np


def _busy(stop_after: float) -> None:
    """Another process's work: matrix products on torch's default threads (one per core)."""
    import torch

    torch.set_num_threads(os.cpu_count() or 1)
    a = torch.randn(400, 400)
    t = time.perf_counter()
    while time.perf_counter() - t < stop_after:
        a = torch.tanh(a @ a)


def _rate(fn, n: int) -> tuple[float, object]:
    t = time.perf_counter()
    out = fn()
    return n / (time.perf_counter() - t), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batch", type=int, default=5000, help="points per task")
    ap.add_argument("--tiny-tasks", type=int, default=400)
    ap.add_argument("--busy-points", type=int, default=None, help="points for the busy-machine runs (default points/5)")
    ap.add_argument("--skip-busy", action="store_true")
    args = ap.parse_args()

    import torch

    import solvers
    import cloudpickle

    from sampling.executors import open_executor
    from solvers.region.runs import LabelRuns
    from solvers.ode.parallel import run_batches

    torch.set_num_threads(1)
    system = solvers.seed_system()
    ell = solvers.lyapunov_ellipsoid(system)
    z = np.random.default_rng(0).uniform(system.lower, system.upper, (args.points, system.dim))
    n = len(z)
    solvers.label(system, z[:200])  # warm-up (first-call set-up)
    rows = []
    r_here, ref = _rate(lambda: solvers.label_details(system, z, batch_size=args.batch), n)
    rows.append(("in-process, 1 torch thread", r_here, 0.0))
    t0 = time.perf_counter()
    with open_executor(f"processes={args.workers}") as ex:
        solvers.label_details(system, z[:8 * args.workers], executor=ex, batch_size=8)  # workers up and warm
        start = time.perf_counter() - t0
        r, got = _rate(lambda: solvers.label_details(system, z, executor=ex, batch_size=args.batch), n)
        assert np.array_equal(got.labels, ref.labels), "process pool: labels differ from in-process"
        rows.append((f"process pool, {args.workers} processes", r, start))
    t0 = time.perf_counter()
    with open_executor(f"dask={args.workers}") as client:
        solvers.label_details(system, z[:8 * args.workers], executor=client, batch_size=8)
        start = time.perf_counter() - t0
        r, got = _rate(lambda: solvers.label_details(system, z, executor=client, batch_size=args.batch), n)
        assert np.array_equal(got.labels, ref.labels), "LocalCluster: labels differ from in-process"
        rows.insert(1, (f"LocalCluster, {args.workers} workers x 1 thread", r, start))
        # the scheduler's own cost: tasks that do (almost) nothing, through the same path
        zt = np.zeros((args.tiny_tasks, system.dim))
        t = time.perf_counter()
        run_batches(_Sum(), zt, client, batch_size=1, on_result=lambda *a: None)
        tiny = time.perf_counter() - t
        work = LabelRuns(system, ell, 2.25, "dopri5", 1e-5, 1e-5, None, 200_000)
        desc = len(cloudpickle.dumps(work))
        task_bytes = desc + z[: args.batch].nbytes
        print(f"seed case, {n} uniform points, {args.batch} points per task, {os.cpu_count()} cores, "
              f"load average {os.getloadavg()[0]:.1f} at the end")
        print(f"{'executor':38s} {'labels/s':>10s} {'x in-process':>13s} {'start-up [s]':>13s}")
        for name, r, start in rows:
            print(f"{name:38s} {r:10.0f} {r / r_here:13.2f} {start:13.1f}")
        task_s = args.batch / r_here
        print(f"scheduler: {args.tiny_tasks / tiny:.0f} empty tasks/s sustained ({1e3 * tiny / args.tiny_tasks:.2f} ms "
              f"each); a {args.batch}-point labelling task takes {task_s:.2f} s on one core and carries "
              f"{task_bytes / 1e3:.1f} kB ({desc} B of work description, the rest its points): one scheduler keeps "
              f"about {task_s * args.tiny_tasks / tiny:.0f} such workers busy")
        if args.skip_busy:
            return
        nb = args.busy_points or max(1000, n // 20)
        zb = z[:nb]
        cores = os.cpu_count() or 1
        print(f"\nwith another busy process on every core ({nb} points):")
        print(f"{'executor':38s} {'1 thread':>10s} {f'{cores} threads':>10s} {'ratio':>7s}")
        ctx = mp.get_context("spawn")
        results = {}
        for here in (True, False):
            for threads in (1, cores):
                busy = ctx.Process(target=_busy, args=(600.0,), daemon=True)
                busy.start()
                try:
                    time.sleep(2.0)
                    if here:
                        torch.set_num_threads(threads)
                        r, _ = _rate(lambda: solvers.label_details(system, zb, batch_size=args.batch), nb)
                        torch.set_num_threads(1)
                    else:
                        r, _ = _rate(lambda: solvers.label_details(system, zb, executor=client,
                                                                   batch_size=max(1, nb // (2 * args.workers)),
                                                                   worker_threads=threads), nb)
                    results[(here, threads)] = r
                finally:
                    busy.terminate()
                    busy.join()
        for here, name in ((True, "in-process"), (False, f"LocalCluster, {args.workers} workers")):
            a, b = results[(here, 1)], results[(here, cores)]
            print(f"{name:38s} {a:10.0f} {b:10.0f} {a / b:7.2f}")


class _Sum:
    """A task with no work: what is left of its time is the executor's overhead."""

    def __call__(self, z):
        return z.sum()


if __name__ == "__main__":
    main()
