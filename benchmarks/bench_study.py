"""A study of the seed fault's CCT over the PLL gains: one batched run against one call per point.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_study.py [--study cases/study_pll_gains.toml]
        [--loop 12] [--check-all] [--dask]

Side by side in one run, on the study file's points (default 20 x 20 kp x ki, 400 points):

* the study (:func:`solvers.studies.study`): every point's clearing windows and CCT, all points
  simulated together, case building included;
* one-point calls, ``fault_scenario(case)`` then ``clearing_windows`` as a user writes them in a
  loop, on ``--loop`` points spread over the design (every point with ``--check-all``); the
  loop's time for all points is extrapolated from them, and their CCTs are compared with the
  study's;
* with ``--dask``: the same study on a 2-worker Dask LocalCluster, its table compared with the
  one of the first run;
* what a row of a plant family costs: the post-fault states of the seed fault's 1 ms samples
  labelled by the plant alone, by a family of 20 members (the same plant), and by that family
  with its coefficients gathered per row (``bmm``) instead of the low-rank form.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solvers.faults.clearing import clearing_windows  # noqa: E402
from solvers.faults.scenario import fault_scenario  # noqa: E402
from solvers.studies import load_study, study  # noqa: E402


def _cct_ms(r) -> float:
    return np.nan if r.cct is None else 1e3 * r.cct


def family_cost() -> None:
    """Labels/s of one plant against a 20-member family of it, low-rank and gathered, side by side."""
    from solvers.faults.clearing import fault_on_samples
    from solvers.faults.scenario import seed_fault_case
    from solvers.plant.family import PlantFamily
    from solvers.region.labels import label_details

    sc = fault_scenario(seed_fault_case())
    s = fault_on_samples(sc, 1.2, transfer=True)
    z = s.z_post[sc.post_fault.is_state(s.z_post)].repeat(3, 1)
    kw = dict(kind="roa", rtol=1e-8, atol=1e-8)
    times = {}
    t0 = time.perf_counter()
    alone = label_details(sc.post_fault, z, ellipsoid=sc.ellipsoid, **kw)
    times["one plant"] = time.perf_counter() - t0
    for name, low_rank in (("family of 20, low-rank", True), ("family of 20, gathered (bmm)", False)):
        fam = PlantFamily([sc.post_fault] * 20, low_rank=low_rank)
        pts = fam.points(z, torch.arange(len(z)) % 20)
        t0 = time.perf_counter()
        got = label_details(fam, pts, ellipsoid=fam.ellipsoid([sc.ellipsoid] * 20), **kw)
        times[name] = time.perf_counter() - t0
        assert np.array_equal(got.labels, alone.labels)
    print(f"a row's cost ({len(z):,} post-fault states at 1e-8, the same labels in each):")
    for name, t in times.items():
        print(f"  {name:30s} {len(z) / t:7.0f} labels/s   {t / times['one plant']:.2f} x the plant's time")


def main() -> None:
    root = Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser()
    ap.add_argument("--study", default=str(root / "cases" / "study_pll_gains.toml"))
    ap.add_argument("--loop", type=int, default=12, help="one-point calls timed (spread over the design)")
    ap.add_argument("--check-all", action="store_true", help="one-point calls on every point (slow: the loop)")
    ap.add_argument("--dask", action="store_true", help="also the study on a 2-worker Dask LocalCluster")
    a = ap.parse_args()
    torch.set_num_threads(1)
    family_cost()
    spec = load_study(a.study)
    n = spec.n_points
    print(f"study {spec.name}: {n} points, clearing times 0 .. {spec.t_max * 1e3:g} ms, grid "
          f"{spec.resolution * 1e3:g} ms, edges to {spec.tol * 1e3:g} ms")

    t0 = time.perf_counter()
    table = study(spec)
    t_study = time.perf_counter() - t0
    sims = int(table.columns["n_simulations"].sum())
    print(f"study, batched:        {t_study:7.1f} s   ({sims:,} post-fault simulations, "
          f"{int((table.columns['status'] != 'ok').sum())} points without an equilibrium)")

    cases = spec.cases()
    pick = np.arange(n) if a.check_all else np.unique(np.linspace(0, n - 1, min(a.loop, n)).round().astype(int))
    t0 = time.perf_counter()
    diffs, loop_sims = [], 0
    for i in pick:
        r = clearing_windows(fault_scenario(cases[i]), spec.t_max, spec.resolution, tol=spec.tol, horizon=spec.horizon)
        loop_sims += r.n_simulations
        a_ms, b_ms = _cct_ms(r), table.columns["cct"][i]
        diffs.append(0.0 if (np.isnan(a_ms) and np.isnan(b_ms)) else abs(a_ms - b_ms))
    per = (time.perf_counter() - t0) / len(pick)
    t_loop = per * n
    print(f"one call per point:    {t_loop:7.1f} s   ({per:.2f} s per point, {len(pick)} timed"
          f"{'' if a.check_all else ', extrapolated'}; {loop_sims:,} simulations on those)")
    print(f"ratio:                 {t_loop / t_study:7.1f} x")
    d = np.asarray(diffs)
    print(f"CCT, study against one call, on {len(pick)} points: largest difference {np.nanmax(d):.3f} ms, "
          f"{int((d > 1.0).sum())} points over 1 ms, {int((d == 0).sum())} identical")

    if a.dask:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            t0 = time.perf_counter()
            other = study(spec, executor=client)
            t_dask = time.perf_counter() - t0
        same = all(np.array_equal(np.asarray(table.columns[k]), np.asarray(other.columns[k]), equal_nan=True)
                   if table.columns[k].dtype != object else list(table.columns[k]) == list(other.columns[k])
                   for k in table.columns)
        print(f"study on a 2-worker Dask LocalCluster: {t_dask:.1f} s; same table: {same}")


if __name__ == "__main__":
    main()
