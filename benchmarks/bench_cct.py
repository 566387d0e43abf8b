"""Critical clearing time of the seed fault: ground truth, surrogate estimate, guided confirmation.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_cct.py [--budget 3000] [--loop 6]

Side by side in one run: the ground-truth scan (10 ms grid, edges to 0.1 ms), the surrogate
estimate of a post-fault surrogate trained with a modest budget (cached under runs/bench_cct/),
the batched scan against a loop of single simulations (on ``--loop`` of the grid's clearing
times, extrapolated per simulation), and the surrogate-guided confirmation over fault-on
variants sharing the post-fault plant (retained voltages with iq at 1 pu, FRT gains), clearing
times up to ``--check-t-max`` (3 s), with the ground truth checking the retained voltage from
which no CCT exists.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sampling.cct import estimate_cct, fault_on_samples, guided_clearing, train_post_fault  # noqa: E402
from solvers.faults.clearing import clearing_outcomes, clearing_windows  # noqa: E402
from solvers.faults.scenario import FaultScenario, fault_scenario, seed_fault_case  # noqa: E402


def _variants() -> list[tuple[float, float]]:
    """(v, K) of fault-on variants whose WT converter injects iq = 1 pu, id = 0 (K (1 - v) >= 1),
    so that the post-fault plant (iq_post, id ramping from 0) is the seed fault's.  With the fault
    starting where zeta is continuous, retained voltages from 2 % on ride through every clearing
    time up to 3 s; the variants below 2 % have CCTs from 738 ms to about 2 s."""
    out = [(v, 2.0) for v in (0.0, 0.002, 0.004, 0.006, 0.008, 0.01, 0.012, 0.014, 0.016, 0.02, 0.05, 0.2)]
    return out + [(0.005, 5.0), (0.01, 10.0)]


def _ramp_sweep(rates) -> None:
    """CCT of the seed fault for each WT id ramp rate (20 ms grid, edges to 0.1 ms)."""
    from dataclasses import replace

    from solvers.faults.scenario import ramp_plan

    case = seed_fault_case()
    print("  ramp rate [A/s]   CCT [ms]   ramp")
    for r in rates:
        c = case.with_(fault=replace(case.fault, ramp_rate=np.array([r, 0.0])))
        res = clearing_windows(fault_scenario(c), 0.8, 0.02)
        plan = ramp_plan(c)
        how = ("step" if r == 0 else "taken as its limit" if plan.impulse[0]
               else f"integrated, {plan.duration[0] * 1e6:.0f} us")
        print(f"  {r:15.4g}   {res.cct * 1e3:8.1f}   {how}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=int, default=3000)
    ap.add_argument("--loop", type=int, default=6)
    ap.add_argument("--t-max", type=float, default=1.2)
    ap.add_argument("--check-t-max", type=float, default=3.0,
                    help="t_max [s] of the fault-on variants and of the ground-truth scans that check where a CCT "
                    "stops existing")
    ap.add_argument("--out", default="runs/bench_cct")
    ap.add_argument("--ramp-rates", default=None, metavar="R1,R2,...",
                    help="only the seed fault's CCT with the WT id ramp rate replaced by each of these [A/s] "
                    "(0: a step; fast ramps are taken as their limit, solvers.faults.scenario.ramp_plan)")
    a = ap.parse_args()
    if a.ramp_rates is not None:
        _ramp_sweep([float(r) for r in a.ramp_rates.split(",")])
        return
    torch.set_num_threads(1)
    ms = 1e3
    rows = []
    sc = fault_scenario(seed_fault_case())
    t0 = time.perf_counter()
    truth = clearing_windows(sc, a.t_max, 0.01)
    t_truth = time.perf_counter() - t0
    print(truth.summary())
    print(f"ground truth (10 ms grid + refinement to 0.1 ms): {t_truth:.1f} s")

    # batched vs a loop of single simulations (same clearing times, same outcomes)
    sub = truth.t_clear[np.linspace(0, len(truth.t_clear) - 1, a.loop).astype(int)]
    t0 = time.perf_counter()
    loop = np.array([clearing_outcomes(sc, [tc]).stable[0] for tc in sub])
    per_single = (time.perf_counter() - t0) / len(sub)
    t0 = time.perf_counter()
    batched = clearing_outcomes(sc, truth.t_clear).stable
    t_scan = time.perf_counter() - t0
    same = bool(np.array_equal(loop, batched[np.searchsorted(truth.t_clear, sub)])
                and np.array_equal(batched, truth.stable))
    t_loop = per_single * len(truth.t_clear)
    print(f"batched 10 ms scan ({len(truth.t_clear)} clearing times): {t_scan:.1f} s; loop of single simulations: "
          f"{per_single:.2f} s each ({len(sub)} timed) -> {t_loop:.0f} s; same outcomes: {same}")

    out = Path(a.out)
    mp = out / "model.pt"
    if mp.exists():
        from surrogate import StabilitySurrogate

        model = StabilitySurrogate.load(mp, system=sc.post_fault)
        print(f"post-fault surrogate: cached {mp}")
    else:
        t0 = time.perf_counter()
        model, _, _ = train_post_fault(sc, out, budget=a.budget, batch_size=500, final_epochs=100)
        print(f"trained the post-fault surrogate on {a.budget} labels in {time.perf_counter() - t0:.0f} s -> {mp}")
    samples = fault_on_samples(sc, a.t_max)
    runs = [estimate_cct(model, sc, a.t_max, samples=samples) for _ in range(6)]
    est = runs[0]
    t_first = est.seconds
    t_est = float(np.median([r.seconds for r in runs[1:]]))   # warm: the first call pays torch's warm-up
    print(est.summary())
    print(f"estimate: first call {t_first * ms:.1f} ms, then median {t_est * ms:.1f} ms of 5")
    err = None if (est.cct is None or truth.cct is None) else (est.cct - truth.cct) * ms
    e_edges = [e for e, _ in est.edges]
    edge_err = [min((abs(s - e) for e in e_edges), default=np.inf) * ms for s, _, _ in truth.brackets]
    g = guided_clearing(sc, est)
    print(f"guided confirmation of the seed fault: CCT {g.cct} s with {g.n_simulations} simulations")

    # guided confirmation over variants sharing the post-fault plant
    sims, no_cct_from, last_cct = [], None, None
    print(f"\nfault-on variants sharing the post-fault plant, clearing times up to {a.check_t_max:g} s")
    print("  v      K   estimate CCT [ms]  confirmed CCT [ms]  simulations")
    for v, k in _variants():
        var = fault_scenario(seed_fault_case(v, k))
        vs = FaultScenario(var.fault_on, sc.post_fault, var.start, sc.ellipsoid, var.transfer, name=f"v={v},K={k}")
        e = estimate_cct(model, vs, a.check_t_max)
        gv = guided_clearing(vs, e)
        fmt = (lambda c: "none <= t_max" if c is None else f"{c * ms:.1f}")
        print(f"  {v:.3f} {k:4g}  {fmt(e.cct):>17s}  {fmt(gv.cct):>18s}  {gv.n_simulations:11d}")
        if gv.cct is not None:
            sims.append(gv.n_simulations)
            last_cct = v if (last_cct is None or v > last_cct) else last_cct
        elif no_cct_from is None or v < no_cct_from:
            no_cct_from = v
    # the surrogate's verdict "no CCT up to t_max" checked by the ground-truth scan, further out
    checks = {}
    for v in sorted({x for x in (last_cct, no_cct_from) if x is not None}):
        var = fault_scenario(seed_fault_case(v, 10.0))
        vs = FaultScenario(var.fault_on, sc.post_fault, var.start, sc.ellipsoid, var.transfer)
        r = clearing_windows(vs, a.check_t_max, 0.1)
        checks[f"{v:.3f}"] = "none" if r.cct is None else f"{r.cct * ms:.1f} ms"
        print(f"ground truth at v = {v:.3f} (100 ms grid up to {a.check_t_max:g} s): CCT "
              f"{'none: stable for every clearing time up to t_max' if r.cct is None else f'{r.cct * ms:.1f} ms'}")

    t_fo = samples.seconds
    rows = [
        ("ground-truth CCT (0.1 ms)", f"{truth.cct * ms:.1f} ms" if truth.cct is not None else "none <= t_max", ""),
        ("surrogate CCT", f"{est.cct * ms:.1f} ms" if est.cct is not None else "none <= t_max",
         f"error {err:+.2f} ms (goal |e| <= 2)" if err is not None else ""),
        ("windows found", f"{len(est.windows)} of {len(truth.windows)}", "goal: all"),
        ("edge errors", ", ".join(f"{x:.2f} ms" for x in edge_err) or "none", "goal <= 2 ms each"),
        ("estimate vs 10 ms scan", f"{t_scan / t_est:.0f}x", f"estimate {t_est * ms:.1f} ms warm (first call "
         f"{t_first * ms:.1f} ms: {t_scan / t_first:.0f}x), scan {t_scan:.1f} s (goal >= 1000x)"),
        ("  counting the fault-on run", f"{t_scan / (t_est + t_fo):.0f}x", f"fault-on run {t_fo * ms:.0f} ms"),
        ("  vs scan + refinement", f"{t_truth / t_est:.0f}x / {t_truth / (t_est + t_fo):.0f}x",
         "without / with the fault-on run"),
        ("batched scan vs loop", f"{t_loop / t_scan:.0f}x", f"same outcomes: {same} (goal >= 20x)"),
        ("guided confirmation", f"{np.mean(sims):.1f} sims on average" if sims else "n/a",
         f"over {len(sims)} variants with a CCT, seed {g.n_simulations} (goal <= 4)"),
        (f"no CCT up to {a.check_t_max:g} s from", "n/a" if no_cct_from is None else f"v = {no_cct_from:.3f}",
         f"last variant with a CCT v = {last_cct}; ground truth {checks}"),
    ]
    print("\n" + "\n".join(f"{a_:28s} {b_:24s} {c_}" for a_, b_, c_ in rows))


if __name__ == "__main__":
    main()
