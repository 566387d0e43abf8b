"""Labelling throughput on the seed case, side by side with the tools a user would otherwise pick.

    python benchmarks/bench_labels.py [--n 100000] [--subset 200] [--rtol 1e-5]
                                      [--sizes 1000,10000,100000,1000000] [--threads 1] [--no-1m]
                                      [--compiled] [--cores 2] [--profile compiled]

* batch-size scaling: labels/s and peak memory for each of ``--sizes`` points in one call, with
  the term-by-term right-hand side (``PlantSystem(case, engine="elementwise")``), the fused one
  (default) and, with ``--compiled``, the compiled engine (``engine="compiled"``: the integrator's loop compiled;
  its first call, compilation included, and the warm second call are both reported) side by side,
  each in a fresh worker process (``--threads`` torch threads) so that the peak RSS of each is
  its own;
* ``--profile ENGINE``: only ``torch.profiler``'s table of a warm labelling call of ``n`` points
  with that engine (where the time goes), nothing else;
* ``--cores K``: the same ``n`` points on a pool of K worker processes of one thread each, eager
  and compiled, first call (worker start and compilation included) and warm;

* this project: ``solvers.label`` on ``n`` uniform points of the docs/model.md domain (``tlroa``,
  T = 2.25 s, dopri5 with early exit);
* scipy: ``solve_ivp(method="RK45")`` at the same tolerances, one trajectory at a time, over the
  plain single-trajectory right-hand side of :mod:`solvers.plant.reference` (the docs/model.md
  ``(theta, zeta)`` form with a Newton solve inside), with a terminal event on entering the
  initial region;
* torchode (if installed): its batched Dopri5 on the same points, same tolerances, over this
  project's batched right-hand side, no events (it has none), labelled by the end point (the
  initial region is positively invariant, so "inside at T" equals "entered by T").

The comparisons run on a subset and are reported as ratios of labels per second, measured in
the same run.  Agreement of the labels with this project's is printed too.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch

from solvers import label_details, lyapunov_ellipsoid, seed_case
from solvers.region.labels import LABEL_ATOL, LABEL_RTOL
from solvers.plant.model import PlantSystem
from solvers.plant.reference import ReferencePlant


def seed_points(n: int, seed: int, engine: str | None = None):
    """The seed case, its plant (with ``engine``), its initial region and ``n`` uniform points of its domain."""
    case = seed_case()
    system = PlantSystem(case, engine=engine)
    return case, system, lyapunov_ellipsoid(system), np.random.default_rng(seed).uniform(
        system.lower, system.upper, size=(n, system.dim))


def scipy_labels(case, system, ell, z, T, rtol, atol):
    from scipy.integrate import solve_ivp

    ref = ReferencePlant(case)
    c = ell.level
    P = ell.P
    z0 = ell.center

    def event(t, y):
        zz = ref.to_z(y, t, 0)
        d = zz - z0
        return d @ P @ d - c

    event.terminal = True
    out = np.zeros(len(z), dtype=bool)
    for i, zi in enumerate(z):
        y0 = ref.from_z(zi, 0.0, 0)
        if event(0.0, y0) <= 0:
            out[i] = True
            continue
        sol = solve_ivp(lambda t, y: ref.rhs(t, y, 0), (0.0, T), y0, method="RK45", rtol=rtol, atol=atol,
                        events=event)
        out[i] = sol.status == 1
    return out


def torchode_labels(system, ell, z, T, rtol, atol):
    import torchode as to

    zz = torch.as_tensor(z, dtype=torch.float64)
    x0 = system.to_state(zz, None, None)
    stage = torch.zeros(len(z), dtype=torch.long)

    def f(t, y):
        return system.rhs(t, y, stage[: y.shape[0]])

    term = to.ODETerm(f)
    method = to.Dopri5(term=term)
    ctrl = to.IntegralController(atol=atol, rtol=rtol, term=term)
    solver = to.AutoDiffAdjoint(method, ctrl)
    t_eval = torch.tensor([0.0, T], dtype=torch.float64).expand(len(z), 2)
    sol = solver.solve(to.InitialValueProblem(y0=x0, t_eval=t_eval))
    zT = system.to_z(sol.ys[:, -1], None, None)
    return ell.contains(zT).numpy()


def _worker(engine, n, threads, seed, rtol, atol, repeat, q):
    torch.set_num_threads(threads)
    case, system, ell, z = seed_points(n, seed, engine)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        res = label_details(system, z, case.horizon, "tlroa", ellipsoid=ell, rtol=rtol, atol=atol)
        times.append(time.perf_counter() - t)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    q.put((times, (rss1 - rss0) / 1024, rss1 / 1024, res.labels))


def run_worker(engine, n, threads, seed, rtol, atol, repeat=1):
    """(times [s], peak RSS growth [MiB], peak RSS [MiB], labels) of one fresh process."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_worker, args=(engine, n, threads, seed, rtol, atol, repeat, q))
    p.start()
    out = q.get()
    p.join()
    return out


def scaling(args) -> None:
    sizes = [int(v) for v in args.sizes.split(",") if v]
    if args.no_1m:
        sizes = [n for n in sizes if n < 1_000_000]
    engines = ["elementwise", "fused"] + (["compiled"] if args.compiled else [])
    print(f"batch-size scaling, {args.threads} torch thread(s) per worker, fresh process per cell")
    print(f"{'points':>9s} {'engine':>12s} {'time [s]':>9s} {'labels/s':>10s} {'peak RSS +MiB':>14s} "
          f"{'x elem':>7s} {'same labels':>11s}  first call (compilation)")
    rates = {}
    for n in sizes:
        got = {}
        for eng in engines:
            repeat = 2 if eng == "compiled" else 1
            times, grow, peak, labels = run_worker(eng, n, args.threads, args.seed, args.rtol, args.atol, repeat)
            got[eng] = labels
            rates[eng, n] = n / times[-1]
            ratio = rates[eng, n] / rates["elementwise", n]
            same = "" if eng == "elementwise" else f"{int((labels == got['elementwise']).sum())}/{n}"
            first = f"  {times[0]:.1f} s ({n / times[0]:.0f} labels/s)" if repeat > 1 else ""
            print(f"{n:9d} {eng:>12s} {times[-1]:9.2f} {rates[eng, n]:10.0f} {grow:14.0f} {ratio:7.2f} {same:>11s}"
                  f"{first}", flush=True)
    big = [n for n in sizes if n >= 100_000]
    if len(big) > 1:
        for eng in engines:
            print(f"{eng}: rate at {big[-1]} / rate at {big[0]} = {rates[eng, big[-1]] / rates[eng, big[0]]:.2f}")
    print()


def _pool_worker_init():
    torch.set_num_threads(1)


def cores(args) -> None:
    """labels/s of ``n`` points on a pool of ``--cores`` single-thread worker processes."""
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing as mp

    k = args.cores
    print(f"{args.n} points on {k} worker processes (one torch thread each), {k} tasks")
    print(f"{'engine':>12s} {'first call [s]':>15s} {'warm [s]':>9s} {'warm labels/s':>14s}")
    for eng in ("fused", "compiled"):
        case, system, ell, z = seed_points(args.n, args.seed, eng)  # the workers run the plant's engine
        with ProcessPoolExecutor(k, mp_context=mp.get_context("spawn"), initializer=_pool_worker_init) as pool:
            times = []
            for _ in range(2):
                t = time.perf_counter()
                label_details(system, z, case.horizon, "tlroa", ellipsoid=ell, rtol=args.rtol, atol=args.atol,
                              executor=pool, batch_size=-(-args.n // k), worker_threads=1)
                times.append(time.perf_counter() - t)
        print(f"{eng:>12s} {times[0]:15.2f} {times[1]:9.2f} {args.n / times[1]:14.0f}   "
              f"({args.n / times[1] / 5e4:.2f} of the 50,000 labels/s goal)", flush=True)
    print()


def profile(args) -> None:
    """Where a warm labelling call spends its time: the operators by self CPU time (one thread)."""
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    torch.set_num_threads(1)
    case, system, ell, z = seed_points(args.n, args.seed, args.profile)
    label_details(system, z[: min(args.n, 20000)], case.horizon, "tlroa", ellipsoid=ell, rtol=args.rtol, atol=args.atol)
    with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
        t = time.perf_counter()
        label_details(system, z, case.horizon, "tlroa", ellipsoid=ell, rtol=args.rtol, atol=args.atol)
        wall = time.perf_counter() - t
    print(f"engine {args.profile}, {args.n} points, warm call under the profiler: {wall:.2f} s wall")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=25))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000, help="points labelled by this project")
    ap.add_argument("--subset", type=int, default=200, help="points for the scipy loop and torchode")
    ap.add_argument("--rtol", type=float, default=LABEL_RTOL)
    ap.add_argument("--atol", type=float, default=LABEL_ATOL)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sizes", default="1000,10000,100000,1000000", help="batch sizes for the scaling table")
    ap.add_argument("--no-1m", action="store_true", help="skip the 1,000,000-point case")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per scaling worker")
    ap.add_argument("--compiled", action="store_true", help="also time the compiled engine (engine='compiled')")
    ap.add_argument("--cores", type=int, default=0, help="also label --n points on this many worker processes")
    ap.add_argument("--no-scaling", action="store_true")
    ap.add_argument("--profile", default=None, metavar="ENGINE",
                    help="only profile a warm labelling of --n points with this engine (fused, elementwise, "
                         "compiled): torch.profiler's operators by self CPU time, then exit")
    args = ap.parse_args()
    if args.profile:
        profile(args)
        return
    if not args.no_scaling:
        scaling(args)
    if args.cores:
        cores(args)

    torch.set_num_threads(max(1, torch.get_num_threads()))
    case, system, ell, z = seed_points(args.n, args.seed)
    T = case.horizon
    sub = z[: args.subset]

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = time.perf_counter()
    res = label_details(system, z, T, "tlroa", ellipsoid=ell, rtol=args.rtol, atol=args.atol)
    dt_ours = time.perf_counter() - t
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    ours_rate = args.n / dt_ours
    ours_sub = res.labels[: args.subset]

    rows = [("this project (batched dopri5, early exit)", args.n, dt_ours, ours_rate, 1.0, 1.0)]

    t = time.perf_counter()
    sp = scipy_labels(case, system, ell, sub, T, args.rtol, args.atol)
    dt_sp = time.perf_counter() - t
    sp_rate = len(sub) / dt_sp
    rows.append(("scipy solve_ivp RK45, one at a time", len(sub), dt_sp, sp_rate, ours_rate / sp_rate,
                 float((sp == ours_sub).mean())))

    try:
        import torchode  # noqa: F401
    except ImportError:
        rows.append(("torchode (not installed)", 0, float("nan"), float("nan"), float("nan"), float("nan")))
    else:
        n_to = min(len(z), max(len(sub), 20_000))
        t = time.perf_counter()
        tl = torchode_labels(system, ell, z[:n_to], T, args.rtol, args.atol)
        dt_to = time.perf_counter() - t
        to_rate = n_to / dt_to
        rows.append(("torchode Dopri5, batched, no early exit", n_to, dt_to, to_rate, ours_rate / to_rate,
                     float((tl == res.labels[:n_to]).mean())))

    print(f"seed case, tlroa, T = {T} s, rtol = {args.rtol:g}, atol = {args.atol:g}, "
          f"{torch.get_num_threads()} torch threads")
    print(f"stable fraction {res.labels.mean():.4f}; statuses {np.bincount(res.status, minlength=2).tolist()}")
    print(f"peak memory (max RSS growth during the batched run): {(rss1 - rss0) / 1024:.0f} MiB "
          f"(max RSS {rss1 / 1024:.0f} MiB)")
    print()
    print(f"{'engine':44s} {'points':>8s} {'time [s]':>9s} {'labels/s':>10s} {'ours/that':>10s} {'agree':>7s}")
    for name, n, d, r, ratio, agree in rows:
        print(f"{name:44s} {n:8d} {d:9.2f} {r:10.0f} {ratio:10.1f} {agree:7.3f}")
    print()
    print(f"in-process, default engine: {ours_rate:.0f} labels/s; {ours_rate / sp_rate:.0f}x the scipy loop")


if __name__ == "__main__":
    main()
